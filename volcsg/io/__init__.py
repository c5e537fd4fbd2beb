"""Files in and out: the mesh format registry (arrays only), atomic writes, MeshLab
projects, preview pictures.  Nothing here imports the Mesh class."""
