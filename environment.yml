# Conda environment with the same dependencies as pyproject.toml's [all] and [test] extras.
#   conda env create -f environment.yml && conda activate humocap
# (Off-screen rendering on a headless Linux machine also needs the system's EGL: see scripts/setup.sh.)
name: humocap
channels:
  - conda-forge
dependencies:
  - python>=3.10
  - numpy>=1.24
  - scipy>=1.11
  - matplotlib>=3.7
  - ipywidgets>=8.1
  - jupyterlab>=4.2
  - ipykernel>=6.29
  - pyvista>=0.44
  - av>=14
  - pytest>=8
  - hypothesis>=6.100
  - nbclient>=0.10
  - nbformat>=5.10
  - pip
  - pip:
      - opencv-contrib-python-headless>=4.8
      - trame>=3.6
      - trame-vtk>=2.8
      - trame-vuetify>=2.7
      - trame-pyvista>=0.3.6
      - anywidget>=0.9
      - pygltflib>=1.16
      - playwright>=1.65,<1.66
      - -e .
