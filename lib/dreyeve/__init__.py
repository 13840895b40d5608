"""dreyeve: helper library of the dreyeve-study notebooks.

Submodules:
    paths     repository-anchored paths (data/, reports/, params/, notebooks/)
    data      reader of the public DR(eye)VE release layout
    profiles  parameter profiles (params/<profile>.yaml) and their datasets
    runner    papermill runner that regenerates reports/<profile>/
    report    helpers notebooks use to save figures, tables and provenance
"""

__version__ = "0.1.0"
