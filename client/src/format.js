// Generated from pipeline/leafcube/sidecar/format.py by `make generate`: do not edit.
/**
 * The sidecar format's declaration (counts, arrays in buffer order, manifest keys, shared constants).
 * The arithmetic is specified in pipeline/leafcube/sidecar/__init__.py.
 * @module leafcube-client/format
 */

/** @param {any} value @returns {any} */
function deepFreeze(value) {
  if (value !== null && typeof value === 'object') {
    for (const item of Object.values(value)) deepFreeze(item);
    Object.freeze(value);
  }
  return value;
}

/** @type {import('./format.d.ts').FormatDeclaration} */
export const FORMAT = deepFreeze({
  "name": "leafcube.sidecar",
  "version": "1.3",
  "alignment": 16,
  "counts": [
    {
      "symbol": "P",
      "key": "planes",
      "since": "1.0",
      "minimum": 1,
      "maximum": null,
      "description": "P planes the nodes use."
    },
    {
      "symbol": "N",
      "key": "nodes",
      "since": "1.0",
      "minimum": 1,
      "maximum": null,
      "description": "N nodes, the root first."
    },
    {
      "symbol": "L",
      "key": "leafs",
      "since": "1.0",
      "minimum": 1,
      "maximum": null,
      "description": "L leafs (BSP numbering)."
    },
    {
      "symbol": "S",
      "key": "samples",
      "since": "1.0",
      "minimum": 0,
      "maximum": null,
      "description": "S ambient samples."
    },
    {
      "symbol": "K",
      "key": "lights",
      "since": "1.1",
      "minimum": 0,
      "maximum": 65535,
      "description": "K world lights."
    },
    {
      "symbol": "C",
      "key": "clusters",
      "since": "1.1",
      "minimum": 0,
      "maximum": null,
      "description": "C visibility clusters; 0 without vis data."
    },
    {
      "symbol": "M",
      "key": "visibleLights",
      "since": "1.1",
      "minimum": 0,
      "maximum": null,
      "description": "M entries of visibleLights."
    },
    {
      "symbol": "R",
      "key": "staticProps",
      "since": "1.2",
      "minimum": 0,
      "maximum": null,
      "description": "R static props (sprp records, lump order); 0 when none were decoded."
    },
    {
      "symbol": "Q",
      "key": "bakedMeshes",
      "since": "1.2",
      "minimum": 0,
      "maximum": null,
      "description": "Q baked-lighting meshes (.vhv mesh headers) of all baked props."
    },
    {
      "symbol": "V",
      "key": "bakedVertices",
      "since": "1.2",
      "minimum": 0,
      "maximum": null,
      "description": "V baked vertex colours of all baked meshes."
    }
  ],
  "arrays": [
    {
      "name": "propOrigins",
      "dtype": "float32",
      "shape": [
        "R",
        3
      ],
      "since": "1.2",
      "description": "origin x, y, z of each static prop (Source units)"
    },
    {
      "name": "propAngles",
      "dtype": "float32",
      "shape": [
        "R",
        3
      ],
      "since": "1.2",
      "description": "pitch, yaw, roll of each static prop (degrees)"
    },
    {
      "name": "propScales",
      "dtype": "float32",
      "shape": [
        "R"
      ],
      "since": "1.2",
      "description": "uniform scale of each prop (1 where the layout has none)"
    },
    {
      "name": "propFades",
      "dtype": "float32",
      "shape": [
        "R",
        2
      ],
      "since": "1.2",
      "description": "fadeMinDist, fadeMaxDist of each prop (Source units)"
    },
    {
      "name": "propInfo",
      "dtype": "int32",
      "shape": [
        "R",
        4
      ],
      "since": "1.2",
      "description": "model (index into staticProps.models), skin, flags (STATIC_PROP_* as stored), lighting origin source (0 stored lightingOrigin, 1 MDL illumposition, 2 fallback)"
    },
    {
      "name": "propLightingOrigins",
      "dtype": "float32",
      "shape": [
        "R",
        3
      ],
      "since": "1.2",
      "description": "the point each prop is lit at, x, y, z (Source units)"
    },
    {
      "name": "propBaked",
      "dtype": "int32",
      "shape": [
        "R",
        2
      ],
      "since": "1.2",
      "description": "first row in bakedMeshes and row count of each prop (0, 0: not baked)"
    },
    {
      "name": "bakedMeshes",
      "dtype": "int32",
      "shape": [
        "Q",
        3
      ],
      "since": "1.2",
      "description": "lod, first row in bakedColors, vertex count of each .vhv mesh (file order)"
    },
    {
      "name": "bakedColors",
      "dtype": "uint8",
      "shape": [
        "V",
        4
      ],
      "since": "1.2",
      "description": "r, g, b, a of each baked vertex as stored (the .vhv's BGRA reordered); linear = (2c/255)^2.2"
    },
    {
      "name": "leafContents",
      "dtype": "int32",
      "shape": [
        "L"
      ],
      "since": "1.2",
      "description": "contents of every leaf (dleaf_t, raw bits); solid where contents & 0x1 (CONTENTS_SOLID)"
    },
    {
      "name": "leafVis",
      "dtype": "int16",
      "shape": [
        "L",
        2
      ],
      "since": "1.1",
      "description": "cluster (-1: none) and flags (0x1 sky, 0x2 radial, 0x4 2D sky) of every leaf"
    },
    {
      "name": "lightParams",
      "dtype": "float32",
      "shape": [
        "K",
        16
      ],
      "since": "1.1",
      "description": "origin, intensity, normal, stopdot, stopdot2, exponent, radius, constant, linear, quadratic attenuation"
    },
    {
      "name": "lightInfo",
      "dtype": "int32",
      "shape": [
        "K",
        3
      ],
      "since": "1.1",
      "description": "type (0 surface, 1 point, 2 spot, 3 skylight), style (0..63), flags (0x1 in the ambient cube)"
    },
    {
      "name": "clusterLights",
      "dtype": "int32",
      "shape": [
        "C+1",
        2
      ],
      "since": "1.1",
      "description": "first, count into visibleLights; row 0 lists every light, row c + 1 those cluster c sees"
    },
    {
      "name": "visibleLights",
      "dtype": "uint16",
      "shape": [
        "M"
      ],
      "since": "1.1",
      "description": "light indices, strictly ascending within each list"
    },
    {
      "name": "planes",
      "dtype": "float32",
      "shape": [
        "P",
        4
      ],
      "since": "1.0",
      "description": "normal x, y, z and dist of each plane a node uses"
    },
    {
      "name": "nodes",
      "dtype": "int32",
      "shape": [
        "N",
        3
      ],
      "since": "1.0",
      "description": "plane, front child, back child (child < 0: leaf -1 - child); pre-order from the root"
    },
    {
      "name": "leafBounds",
      "dtype": "int16",
      "shape": [
        "L",
        6
      ],
      "since": "1.0",
      "description": "mins x, y, z, maxs x, y, z of every leaf"
    },
    {
      "name": "leafAmbient",
      "dtype": "int32",
      "shape": [
        "L",
        3
      ],
      "since": "1.0",
      "description": "source leaf (-1: unlit), first sample, sample count, borrowing resolved"
    },
    {
      "name": "samplePositions",
      "dtype": "uint8",
      "shape": [
        "S",
        3
      ],
      "since": "1.0",
      "description": "sample position quantised in the source leaf's bounds"
    },
    {
      "name": "sampleColors",
      "dtype": "uint8",
      "shape": [
        "S",
        6,
        3
      ],
      "since": "1.0",
      "description": "r, g, b of each cube face +X, -X, +Y, -Y, +Z, -Z"
    },
    {
      "name": "sampleExponents",
      "dtype": "int8",
      "shape": [
        "S",
        6
      ],
      "since": "1.0",
      "description": "signed exponent of each face"
    }
  ],
  "keys": [
    {
      "name": "format",
      "since": "1.0"
    },
    {
      "name": "formatVersion",
      "since": "1.0"
    },
    {
      "name": "byteOrder",
      "since": "1.0"
    },
    {
      "name": "generator",
      "since": "1.0"
    },
    {
      "name": "source",
      "since": "1.0"
    },
    {
      "name": "lighting",
      "since": "1.0"
    },
    {
      "name": "coordinates",
      "since": "1.0"
    },
    {
      "name": "counts",
      "since": "1.0"
    },
    {
      "name": "buffer",
      "since": "1.0"
    },
    {
      "name": "arrays",
      "since": "1.0"
    },
    {
      "name": "worldLights",
      "since": "1.1"
    },
    {
      "name": "lightStyles",
      "since": "1.1"
    },
    {
      "name": "staticProps",
      "since": "1.2"
    },
    {
      "name": "lightingOrigins",
      "since": "1.2"
    }
  ],
  "constants": {
    "lightTypes": {
      "surface": 0,
      "point": 1,
      "spot": 2,
      "sky": 3
    },
    "leafFlags": {
      "sky": 1,
      "radial": 2,
      "sky2d": 4
    },
    "lightFlags": {
      "inAmbientCube": 1
    },
    "leafContents": {
      "solid": 1
    },
    "localLights": 4,
    "surfaceEmitterMin": 0.01,
    "lightStyleCount": 64,
    "lightStyleRate": 10,
    "testingStyle": 63,
    "builtinPatterns": [
      "m",
      "mmnmmommommnonmmonqnmmo",
      "abcdefghijklmnopqrstuvwxyzyxwvutsrqponmlkjihgfedcba",
      "mmmmmaaaaammmmmaaaaaabcdefgabcdefg",
      "mamamamamama",
      "jklmnopqrstuvwxyzyxwvutsrqponmlkj",
      "nmonqnmomnmomomno",
      "mmmaaaabcdefgmmmmaaaammmaamm",
      "mmmaaammmaaammmabcdefaaaammmmabcdefmmmaaaa",
      "aaaaaaaazzzzzzzz",
      "mmamammmmammamamaaamammma",
      "abcdefghijklmnopqrrqponmlkjihgfedcba",
      "mmnnmmnnnmmnn"
    ],
    "cubeFaceOrder": [
      "+x",
      "-x",
      "+y",
      "-y",
      "+z",
      "-z"
    ],
    "bufferUriPattern": "^[A-Za-z0-9_][A-Za-z0-9._-]*$"
  }
});
