"""The models (SDF, meshes, textures, the pad layout), installed as `vioquad_drake._data.models`
and found through `vioquad_drake.core.paths.MODELS_DIR`; Drake reads them as
`package://vioquad_models/...` (package.xml)."""
