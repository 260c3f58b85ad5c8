"""napari plugin of tissuestress: read segmentations, draw junction graphs, infer stress.

The plugin is thin: every number it shows comes from :mod:`tissuestress` (``io``, ``graph``,
``edges``, ``inference``, ``plots``). Contributions are declared in ``napari.yaml``:

* reader ``tissuestress.get_reader`` (:mod:`._reader`): label movies, skeleton images and
  folders of frames, as read by :func:`tissuestress.io.read_frames`, opened as a Labels layer;
* sample ``tissuestress.sample_movie`` (:mod:`._sample_data`): the bundled simulated movie
  with its ground-truth stress in the layer metadata;
* widgets "Junctions" and "Stress" (:mod:`._widgets`).

This module imports no Qt (napari imports it while scanning plugins); the conversions to layer
data live in the Qt-free :mod:`._core`.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
