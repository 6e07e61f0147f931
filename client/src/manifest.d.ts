/**
 * The sidecar's manifest: read manifest.json, check format and version first, then the whole layout once against
 * the format's declaration, and return it as a frozen SidecarLayout.
 * @module leafcube-client/manifest
 */

import type { FormatDeclaration } from './format.js';
import type { LightStyleEntry } from './lighting.js';

/** The `format` string of a sidecar manifest: "leafcube.sidecar". */
export declare const FORMAT_NAME: 'leafcube.sidecar';
/** The sidecar format version this reader implements (FORMAT.version); it reads any of the same major. */
export declare const FORMAT_VERSION: string;
/** The major format version this reader accepts (1). */
export declare const SUPPORTED_MAJOR_VERSION: number;
/** Every array starts at a multiple of this many bytes (16) in the uncompressed buffer. */
export declare const ALIGNMENT: 16;
/** The cube face order of the format and of every cube written: +X, -X, +Y, -Y, +Z, -Z. */
export declare const CUBE_FACE_ORDER: readonly ['+x', '-x', '+y', '-y', '+z', '-z'];
/** The default limit on the uncompressed buffer (256 MiB); `maxByteLength` in the options changes it. */
export declare const MAX_BUFFER_BYTES: number;
/** The most bytes of manifest.json the reader parses (1 MiB). */
export declare const MAX_MANIFEST_BYTES: number;
/** The most world lights a sidecar may have (65535, the declared maximum: visibleLights holds uint16 indices). */
export declare const MAX_LIGHTS: 65535;

/** Whether `name` is a plain file name beside the manifest (the only buffer.uri a sidecar may have). */
export declare function isPlainFileName(name: unknown): name is string;

export type TypedArrayConstructor =
  | Int8ArrayConstructor
  | Uint8ArrayConstructor
  | Int16ArrayConstructor
  | Uint16ArrayConstructor
  | Int32ArrayConstructor
  | Float32ArrayConstructor;

/** The typed-array constructor of a declared dtype ('option' SidecarError for another). */
export declare function typedArrayOf(dtype: string): TypedArrayConstructor;

/**
 * P planes, N nodes, L leafs, S samples; (1.1) K lights, C clusters, M visible-light entries; (1.2) R static props,
 * Q baked meshes, V baked vertices (0 in a sidecar older than the count).
 */
export interface SidecarCounts {
  readonly planes: number;
  readonly nodes: number;
  readonly leafs: number;
  readonly samples: number;
  readonly lights: number;
  readonly clusters: number;
  readonly visibleLights: number;
  readonly staticProps: number;
  readonly bakedMeshes: number;
  readonly bakedVertices: number;
  /** Any other count of the declaration read with (`options.format`). */
  readonly [key: string]: number;
}

/** One array of the buffer, checked. */
export interface ArrayLayout {
  readonly name: string;
  readonly dtype: string;
  readonly shape: ReadonlyArray<number>;
  /** Elements (the product of the shape). */
  readonly count: number;
  /** In the uncompressed buffer, a multiple of the alignment. */
  readonly byteOffset: number;
  readonly byteLength: number;
  readonly sha256: string | undefined;
}

/**
 * Everything a manifest says about its buffer, checked once (frozen). Made by parseLayout; parseSidecar,
 * parseSidecarAsync and the AmbientSidecar constructor take it in place of a manifest and check nothing again.
 */
export interface SidecarLayout {
  /** The parsed manifest.json. */
  readonly manifest: Record<string, any>;
  /** manifest.json's bytes (the UTF-8 of its text) when given as bytes or text, for manifestSha256; else null. */
  readonly manifestBytes: Uint8Array | null;
  /** The format declaration it was checked against (FORMAT unless `options.format`). */
  readonly declaration: FormatDeclaration;
  /** formatVersion. */
  readonly version: string;
  /** Every declared count (0 for those newer than the version). */
  readonly counts: SidecarCounts;
  /** lighting.hasAmbient. */
  readonly hasAmbient: boolean;
  readonly compression: 'none' | 'zstd';
  /** buffer.uri: a plain file name beside the manifest. */
  readonly uri: string;
  /** The uncompressed buffer's length. */
  readonly byteLength: number;
  readonly storedByteLength: number;
  readonly sha256: string | undefined;
  readonly storedSha256: string | undefined;
  readonly alignment: number;
  /** The limit byteLength was checked against. */
  readonly maxByteLength: number;
  /** Every array of the version, in the declaration's (buffer) order. */
  readonly arrays: ReadonlyArray<ArrayLayout>;
  /** The manifest's lightStyles (frozen copies), or null when the version has none or the manifest omits them. */
  readonly lightStyles: ReadonlyArray<Readonly<LightStyleEntry>> | null;
  /** The manifest's staticProps (format 1.2; frozen copy), or null when the version has none or the manifest omits it. */
  readonly staticProps: Readonly<StaticPropsInfo> | null;
  /** The manifest's lightingOrigins (format 1.2; frozen copies), or null when the version has none. */
  readonly lightingOrigins: ReadonlyArray<Readonly<EntityLightingOrigin>> | null;
}

/** What was found for one model of the static-prop dictionary (format 1.2). */
export interface ModelFileInfo {
  /** Where its MDL was read from; null: not found or refused. */
  readonly foundIn: 'pakfile' | 'gameDir' | null;
  /** studiohdr_t.illumposition in model space (Source units), or null without a usable MDL. */
  readonly illumPosition: readonly [number, number, number] | null;
  /** Why there is no usable MDL, or null. */
  readonly problem: string | null;
}

/** The manifest's `staticProps` (format 1.2); the records are the prop* arrays. */
export interface StaticPropsInfo {
  /** The sprp game lump's version; null: no sprp lump. */
  readonly lumpVersion: number | null;
  /** Bytes per record; null when there are no records to size. */
  readonly recordSize: number | null;
  readonly compressed: boolean;
  /** null when the records were decoded (possibly none); else why there are no props. */
  readonly reason: string | null;
  /** The model dictionary, paths as stored (propInfo[:, 0] indexes it). */
  readonly models: ReadonlyArray<string>;
  /** One per model. */
  readonly modelFiles: ReadonlyArray<Readonly<ModelFileInfo>>;
  /** How many props got each lighting-origin source (propInfo[:, 3]: 0 stored, 1 illumposition, 2 fallback). */
  readonly lightingOriginSources: Readonly<{ stored: number; illumposition: number; fallback: number }>;
  /** The fallback rule, in words. */
  readonly fallback: string;
  /** Baked per-vertex lighting (.vhv). */
  readonly baked: Readonly<{
    flavour: 'hdr' | 'ldr' | null;
    props: number;
    refused: ReadonlyArray<Readonly<{ prop: number; file: string; reason: string }>>;
    /** Props that would be baked (map flags set, no flag 0x40) but have no file. */
    missing: ReadonlyArray<number>;
    reason: string | null;
  }>;
}

/** An entity with a `lightingorigin` keyvalue (format 1.2). */
export interface EntityLightingOrigin {
  readonly targetname: string | null;
  readonly classname: string | null;
  /** The keyvalue: the targetname of an info_lighting. */
  readonly infoLighting: string;
  /** That info_lighting's origin (Source units), or null (see problem). */
  readonly origin: readonly [number, number, number] | null;
  readonly problem: string | null;
}

/** manifest.json as a parsed object, its text, or its bytes. */
export type ManifestInput = object | string | ArrayBuffer | ArrayBufferView;

/** Options of parseLayout (and of everything that checks a manifest). */
export interface LayoutOptions {
  /** The largest uncompressed buffer to accept (default MAX_BUFFER_BYTES), checked before any allocation. */
  maxByteLength?: number | null;
  /**
   * The format declaration to read with (default FORMAT). For tests of the declaration and of forward
   * compatibility: a declaration with an array of a newer minor version makes the reader require it in sidecars of
   * that version and expose its view in `sidecar.arrays`.
   */
  format?: FormatDeclaration | null;
}

/** Whether a value is a SidecarLayout parseLayout made (not merely an object that looks like one). */
export declare function isSidecarLayout(value: unknown): value is SidecarLayout;

/**
 * Reads and checks a manifest once (format and version first, then the whole layout), before its buffer is
 * fetched. Given a layout, returns it (after checking that the options do not contradict it).
 * @throws SidecarError 'format', 'version', 'manifest', 'layout' or 'option'
 */
export declare function parseLayout(manifest: ManifestInput | SidecarLayout, options?: LayoutOptions): SidecarLayout;

/**
 * Reads and checks a manifest on its own (see parseLayout) and returns the parsed manifest object.
 * @throws SidecarError
 */
export declare function parseManifest(manifest: ManifestInput | SidecarLayout, options?: LayoutOptions): Record<string, any>;
