# Wire contract: reset service of the sim.
service: sim/reset              # relative: __ns:=/robot1 gives /robot1/sim/reset
type: std_srvs/srv/Trigger
qos: services_default
server: sim
clients: [learner, launch]
units: none
doc: >
  Ends the current episode (published as truncated) and resets the env; the next
  observation has step 0 and a new episode index. success=false with a message
  if the sim cannot reset (e.g. shutting down).
