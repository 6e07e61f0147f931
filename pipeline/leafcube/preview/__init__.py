"""The world's faces with their lightmaps as a glTF file (``leafcube preview``): not part of the sidecar.

:mod:`~leafcube.preview.build` reads a map and writes its GLB; :mod:`~leafcube.preview.mesh` builds the
triangles, normals and lightmap colours; :mod:`~leafcube.preview.glb` encodes them; the command's
parser and handler are in :mod:`~leafcube.preview.command`.
"""
