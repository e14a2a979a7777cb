"""File formats: key frames (:mod:`~humocap.io.keyframes`, JSON; posed on a camera rig:
:mod:`~humocap.io.rigkeys`), motion capture
(:mod:`~humocap.io.bvh`), glTF 2.0 (:mod:`~humocap.io.gltf`), CSV tables
(:mod:`~humocap.io.table`), H-Anim X3D/VRML (:mod:`~humocap.io.hanim`), OpenSim's marker
files (:mod:`~humocap.io.trc`, triangulated markers); atomic writes and
file stamps in :mod:`~humocap.io.files`."""
