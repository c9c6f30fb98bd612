# Wire contract: per-step reward, for plotting (PlotJuggler / rqt_plot friendly).
topic: reward
type: std_msgs/msg/Float64
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: sim
subscribers: [recorder]
units: "env reward units (pendulum: negative cost, dimensionless)"
doc: Reward of the last step (published right after each step). Not used for learning; `transition` is.
segments:
  - label: data
    size: 1
    units: reward
    doc: Reward of the last env step.
    validation: {finite: true}
