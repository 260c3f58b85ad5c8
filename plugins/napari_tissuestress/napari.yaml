name: tissuestress
display_name: tissuestress
visibility: public
categories: ["Measurement", "Visualization"]
contributions:
  commands:
    - id: tissuestress.get_reader
      python_name: napari_tissuestress.reader:get_reader
      title: Open a segmentation (labels, skeletons, folders of frames) as Labels
    - id: tissuestress.sample_movie
      python_name: napari_tissuestress.samples:simulated_movie
      title: Load the simulated sheared-tissue movie with its ground-truth stress
    - id: tissuestress.junctions_widget
      python_name: napari_tissuestress.widgets:JunctionsWidget
      title: Junction graph of a Labels layer
    - id: tissuestress.stress_widget
      python_name: napari_tissuestress.widgets:StressWidget
      title: Stress inference (C*, R map) over a Labels movie
  readers:
    - command: tissuestress.get_reader
      accepts_directories: true
      filename_patterns:
        ["*.tif", "*.tiff", "*.png", "*.jpg", "*.jpeg", "*.bmp", "*.npy", "*.npz", "*.zarr"]
  sample_data:
    - key: simulated_movie
      display_name: Simulated sheared tissue (ground-truth stress)
      command: tissuestress.sample_movie
  widgets:
    - command: tissuestress.junctions_widget
      display_name: Junctions
    - command: tissuestress.stress_widget
      display_name: Stress
