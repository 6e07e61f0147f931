/**
 * The sidecar format's declaration, generated from pipeline/leafcube/sidecar/format.py into ./format.js.
 * @module leafcube-client/format
 */

/** A manifest `counts` entry: its symbol in array shapes, its key and the version it arrived in. */
export interface CountDeclaration {
  readonly symbol: string;
  readonly key: string;
  readonly since: string;
  readonly minimum: number;
  readonly maximum: number | null;
  readonly description: string;
}

/** One array of the buffer; `shape` holds count symbols ("L", "C+1") and whole numbers. */
export interface ArrayDeclaration {
  readonly name: string;
  readonly dtype: 'float32' | 'int32' | 'int16' | 'uint16' | 'uint8' | 'int8';
  readonly shape: ReadonlyArray<string | number>;
  readonly since: string;
  readonly description: string;
}

export interface FormatDeclaration {
  readonly name: string;
  readonly version: string;
  readonly alignment: number;
  readonly counts: ReadonlyArray<CountDeclaration>;
  /** In buffer order: a newer version's arrays first. */
  readonly arrays: ReadonlyArray<ArrayDeclaration>;
  readonly keys: ReadonlyArray<{ readonly name: string; readonly since: string }>;
  readonly constants: {
    readonly lightTypes: { readonly surface: number; readonly point: number; readonly spot: number; readonly sky: number };
    readonly leafFlags: { readonly sky: number; readonly radial: number; readonly sky2d: number };
    readonly lightFlags: { readonly inAmbientCube: number };
    /** dleaf_t contents bits (format 1.2): `solid` (CONTENTS_SOLID) marks a solid leaf. */
    readonly leafContents: { readonly solid: number };
    /** Lights shaded per model; every other candidate is folded into the cube. */
    readonly localLights: number;
    /** A surface light gives nothing where its emitter cosine -D . normal is <= this (0.01: ON_EPSILON / 10, the
     * engine's Engine_WorldLightAngle). */
    readonly surfaceEmitterMin: number;
    readonly lightStyleCount: number;
    readonly lightStyleRate: number;
    readonly testingStyle: number;
    readonly builtinPatterns: ReadonlyArray<string>;
    readonly cubeFaceOrder: ReadonlyArray<string>;
    /** buffer.uri: a plain file name beside the manifest (a regular expression, anchored). */
    readonly bufferUriPattern: string;
  };
}

/** The declaration (deeply frozen). */
export const FORMAT: FormatDeclaration;
