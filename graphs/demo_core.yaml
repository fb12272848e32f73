# A small real graph: a GPS-like source and a stateful smoother, recorded.
graph: demo_core
nodes:
  - id: gps
    module: agrigraph.examples.gps_walk
    params: {rate_hz: 20, seed: 1}
    outputs: {fix: /demo/gps/fix}
  - id: smoother
    module: agrigraph.examples.smoother
    params: {alpha: 0.3}
    inputs: {fix: /demo/gps/fix}
    outputs: {smoothed: /demo/gps/smoothed}
record: {path: demo_core.mcap, topics: all}
