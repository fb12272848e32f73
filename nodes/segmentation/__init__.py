"""Crop/weed segmentation (thesis chapter 2, sections 2.2 and 2.3).

Pure library modules (numpy/torch, no Zenoh): ``vegetation`` (NDVI), ``patchnets``
(sNet/cNet, run fully convolutionally), ``voting`` (blob-wise majority voting),
``pixelnet`` (encoder-decoder), ``segmenters`` (the shipped models end to end),
``metrics``, ``datasets``, ``train``, ``evaluate``, ``summarize``. ``node`` wires the
camera topics to a segmenter; ``cli`` registers the commands.
"""

SOIL, CROP, WEED = 0, 1, 2
CLASS_NAMES = ("soil", "crop", "weed")
MODEL_NAMES = ("pixel", "blob", "pixel-synth")  # the shipped weights, nodes/segmentation/weights/<name>.pt
