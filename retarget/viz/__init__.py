"""Looking at skeletons and animations in rerun: ``log`` (one entity kind per function), ``layout`` (placement,
camera, blueprints), ``record`` (recordings of a result or of files), ``viewer`` (the rerun process) and
``preview_mesh`` (a capsule skin for skeletons without a mesh). Skinning itself is :mod:`retarget.mesh`."""
