"""The reference computations every client must reproduce, bit for bit: the ambient-cube lookup
(:mod:`leafcube.reference.lookup`) and lighting at a point (:mod:`leafcube.reference.lighting`).

They depend on the sidecar's declaration and arrays alone, never on the BSP reader.
"""
