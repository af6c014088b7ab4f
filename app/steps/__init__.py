"""The pipeline steps of the workbench, one page (presenter + view) each."""
