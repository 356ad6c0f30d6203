"""Looking at skeletons and animations: rerun recordings and preview meshes."""
