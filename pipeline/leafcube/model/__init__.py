"""Model files a map's static props use: the MDL header (:mod:`.mdl`), where a game-relative file
is found (:mod:`.files`: the map's pakfile, then ``--game-dir``) and the props' baked per-vertex
lighting (``.vhv`` checked against the model's ``.vtx``: :mod:`.vhv`, :mod:`.vtx`, :mod:`.baked`).

Nothing here imports the sidecar: the sidecar's flatten step (:mod:`leafcube.sidecar.props`) calls
these and turns their errors into per-prop warnings and fallbacks.
"""
