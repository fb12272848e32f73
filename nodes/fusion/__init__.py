"""Multi-cue localization of the ground robot (thesis chapter 3, section 3.2) with gtsam.

Pure library modules (no Zenoh): ``timeseries`` (interpolation, node triggering), ``dem``
(GridMap bilinear lookup), ``factors`` (one builder per cue), ``mrf`` (neighbour search),
``estimator`` (online sliding window + offline batch), ``ekf`` (baseline), ``streams`` /
``recording`` (messages to arrays), ``evaluate`` (metrics), ``lidar`` (scan registration),
``bonirob`` (Sugar Beets 2016 importer). ``node.py`` wires the estimator to the topics.
"""
