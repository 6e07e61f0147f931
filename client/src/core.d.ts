/**
 * leafcube client core: parse a sidecar and look up Source leaf ambient cubes (no three.js dependency).
 * @module leafcube-client/core
 */

/** The `format` string of a sidecar manifest: "leafcube.sidecar". */
export declare const FORMAT_NAME: 'leafcube.sidecar';
/** The sidecar format version this reader implements ("1.0"); it reads any 1.x. */
export declare const FORMAT_VERSION: '1.0';
/** The major format version this reader accepts (1). */
export declare const SUPPORTED_MAJOR_VERSION: 1;
/** Every array starts at a multiple of this many bytes (16) in the uncompressed buffer. */
export declare const ALIGNMENT: 16;
/** The cube face order of the format and of every cube written: +X, -X, +Y, -Y, +Z, -Z. */
export declare const CUBE_FACE_ORDER: readonly ['+x', '-x', '+y', '-y', '+z', '-z'];
/** The default limit on the uncompressed buffer (256 MiB); `maxByteLength` in the options changes it. */
export declare const MAX_BUFFER_BYTES: number;
/** The most bytes of manifest.json the reader parses (1 MiB). */
export declare const MAX_MANIFEST_BYTES: number;

/** P planes, N nodes, L leafs, S samples. */
export interface SidecarCounts {
  readonly planes: number;
  readonly nodes: number;
  readonly leafs: number;
  readonly samples: number;
}

/** Zero-copy views of every array of a sidecar (format 1.0). */
export interface SidecarArrays {
  /** [P, 4] normal x, y, z, dist. */
  readonly planes: Float32Array;
  /** [N, 3] plane, children[0] (front), children[1] (back); a child < 0 is the leaf -1 - child. */
  readonly nodes: Int32Array;
  /** [L, 6] mins x, y, z, maxs x, y, z (Source units). */
  readonly leafBounds: Int16Array;
  /** [L, 3] source leaf (-1: unlit), first sample, sample count. */
  readonly leafAmbient: Int32Array;
  /** [S, 3] position quantised in the source leaf's bounds. */
  readonly samplePositions: Uint8Array;
  /** [S, 6, 3] r, g, b of each face (+X, -X, +Y, -Y, +Z, -Z). */
  readonly sampleColors: Uint8Array;
  /** [S, 6] signed exponent of each face. */
  readonly sampleExponents: Int8Array;
}

/** Options of {@link parseSidecar} and {@link parseSidecarAsync}. */
export interface ParseOptions {
  /** Verify buffer.storedSha256, buffer.sha256 and every array's sha256 (parseSidecarAsync only). */
  verifySha256?: boolean;
  /** The manifest's sha256 hex when the caller already knows it (taken as given). */
  manifestSha256?: string | null;
  /** The largest uncompressed buffer to accept (default MAX_BUFFER_BYTES), checked before any allocation. */
  maxByteLength?: number;
}

/** manifest.json as a parsed object, its text, or its bytes. */
export type ManifestInput = object | string | ArrayBuffer | ArrayBufferView;
/** The arrays file exactly as stored (arrays.bin or arrays.bin.zst). */
export type BufferInput = ArrayBuffer | ArrayBufferView;
/** Where a lookup writes its 18 values. */
export type CubeOutput = Float32Array | Float64Array | number[];

/**
 * Reads and checks a manifest on its own (format and version first, then the whole layout), before its buffer
 * is fetched. Throws "AmbientSidecar: ..." errors.
 */
export declare function parseManifest(manifest: ManifestInput, options?: { maxByteLength?: number }): Record<string, any>;

/**
 * Parses a sidecar synchronously: checks the format and version first (major 1), the manifest, the stored
 * length, decodes zstd, checks the arrays and every index, and returns zero-copy views. Does no hashing:
 * `verifySha256` is refused and `manifestSha256` is `options.manifestSha256` or null.
 * @throws Error "AmbientSidecar: ..."
 */
export declare function parseSidecar(manifest: ManifestInput, buffer: BufferInput, options?: ParseOptions): AmbientSidecar;

/**
 * Parses a sidecar like {@link parseSidecar}, verifies the sha256 sums when asked (WebCrypto), and sets
 * `manifestSha256` from the manifest's bytes or text (null where WebCrypto is unavailable).
 * Rejects with Error "AmbientSidecar: ...".
 */
export declare function parseSidecarAsync(
  manifest: ManifestInput,
  buffer: BufferInput,
  options?: ParseOptions,
): Promise<AmbientSidecar>;

/** The lower-case hex sha256 of some bytes, through WebCrypto (`crypto.subtle`). */
export declare function sha256Hex(data: ArrayBuffer | ArrayBufferView): Promise<string>;

/**
 * A parsed, fully validated sidecar with allocation-free lookups in the format's exact arithmetic.
 * Create one with {@link parseSidecar} or {@link parseSidecarAsync}.
 */
export declare class AmbientSidecar {
  /**
   * Validates and views an already uncompressed buffer (byteOffset a multiple of 16).
   * @throws Error "AmbientSidecar: ..."
   */
  constructor(
    manifest: Record<string, any>,
    data: Uint8Array,
    options?: { manifestSha256?: string | null; maxByteLength?: number },
  );
  /** The parsed manifest.json. */
  readonly manifest: Record<string, any>;
  /** The manifest's formatVersion, e.g. "1.0". */
  readonly formatVersion: string;
  /** P, N, L, S. */
  readonly counts: SidecarCounts;
  /** lighting.hasAmbient: false for a map without ambient light. */
  readonly hasAmbient: boolean;
  /** Alias of hasAmbient. */
  readonly lit: boolean;
  /** sha256 hex of the manifest.json bytes as loaded, or null when they were not available. */
  readonly manifestSha256: string | null;
  /** The uncompressed buffer (the views look into it). */
  readonly bytes: Uint8Array;
  /** Zero-copy typed-array views of every array. */
  readonly arrays: SidecarArrays;
  /**
   * The leaf holding a point (Source units): a tie goes to children[0], NaN to children[1]. At most N steps.
   * @returns a leaf index in [0, L)
   */
  findLeaf(x: number, y: number, z: number): number;
  /**
   * The ambient cube at a point (Source units): 18 float32 values, faces +X, -X, +Y, -Y, +Z, -Z, each r, g, b,
   * linear, written into `out` from `offset`. Zeros and false when unlit or the position is NaN/infinite.
   */
  sampleAmbientCube(x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
  /** Like sampleAmbientCube for a point already known to be in `leaf` (no tree walk). */
  sampleAmbientCubeInLeaf(leaf: number, x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
}
