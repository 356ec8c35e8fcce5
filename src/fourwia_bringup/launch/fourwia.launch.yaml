# The fourwia node graph: the vehicle (simulated plant, or the simulated vehicle ECU on CAN
# behind the CAN bridge), the fault diagnosis and the fault-tolerant controller.
#
#   ros2 launch fourwia_bringup fourwia.launch.yaml scenario:=j-turn          (full ROS install)
#   scripts/bringup.py --scenario j-turn                                       (here: reads this)
#
# Written in the subset of the launch_ros YAML front end that fourwia_bringup.launchfile reads
# as well (arg; node with pkg, exec, name, namespace, if/unless, param from a file or
# name/value/type, remap; $(var), $(find-pkg-share), $(equals), $(not-equals); arg choice):
# anything else is refused there, so keep to it. Every parameter default below is the node's
# own default (a test checks), except use_sim_time, true with the lockstep clock, the graph's
# default; the CAN vehicle needs clock:=realtime (it refuses lockstep at start).
# Parameter files are keyed /**: and go only to their own node; relative topic names put a
# whole graph under namespace:=NS; /clock and /diagnostics stay absolute, as ROS defines them
# (clock_topic:=NS/clock keeps two lockstep graphs in one domain apart).
launch:
- arg: {name: namespace, default: '', description: 'namespace of every node and topic of the graph (empty: the root)'}
- arg: {name: vehicle, default: sim, description: 'sim: plant_node on ROS; can: can_vehicle on a CAN bus behind can_bridge_node (give clock:=realtime)', choice: [value: sim, value: can]}
- arg: {name: scenario, default: j-turn, description: 'scenario name (fourwia_plant config/scenarios)'}
- arg: {name: clock, default: lockstep, description: 'lockstep (the plant publishes the sim clock and steps on each command) or realtime', choice: [value: lockstep, value: realtime]}
- arg: {name: clock_topic, default: /clock, description: 'topic of the sim clock (lockstep): /clock, or NS/clock for a second graph in the domain'}
- arg: {name: rate_hz, default: '200.0', description: 'sensor and control rate, Hz'}
- arg: {name: faults, default: scenario, description: "motor faults WHEEL:FACTOR@SECONDS[,...], 'none', or 'scenario' (its own)"}
- arg: {name: mu, default: '-1.0', description: 'true friction; < 0 keeps the scenario value'}
- arg: {name: driver_lag_s, default: '-1.0', description: 'driver corrective steering lag, s; < 0: none'}
- arg: {name: duration_s, default: '0.0', description: 'run length, s; 0 keeps the scenario duration'}
- arg: {name: seed, default: '0', description: 'sensor-noise seed'}
- arg: {name: plant_tire, default: '', description: "the plant's true tire as factors on the nominal Magic Formula (B=0.8,rear.D=1.2)"}
- arg: {name: sensor_faults, default: '', description: 'wheel-speed sensor faults WHEEL:KIND:VALUE@SECONDS[,...]'}
- arg: {name: autostart, default: 'true', description: 'every node configures and activates itself (the plant starts its run once the graph is connected); false: they wait unconfigured for a lifecycle manager (scripts/bringup.py runs one)'}
- arg: {name: controller, default: ftc, description: 'ftc, no-reconfig or open-loop'}
- arg: {name: path_feedback, default: 'true', description: "controller path feedback on the pose (the sim plant's odometry pose; with vehicle:=can the GNSS/INS pose on CAN): false turns it off"}
- arg: {name: k0, default: '30.0', description: 'nominal motor gain of the onboard model, N m per unit command (diag-model-error: 60)'}
- arg: {name: known_mu, default: 'false', description: 'diagnosis with known friction (diag-known-mu)'}
- arg: {name: mu_known, default: '0.8', description: 'the known friction when known_mu'}
- arg: {name: constant_torque_nm, default: '0.0', description: 'controller test drive at a constant torque per wheel, N m (diag-*); 0: control'}
- arg: {name: vehicle_params, default: $(find-pkg-share fourwia_model)/config/vehicle.yaml, description: 'nominal vehicle parameter file of the onboard nodes'}
- arg: {name: diagnosis_params, default: $(find-pkg-share fourwia_diagnosis)/config/diagnosis.yaml, description: 'diagnosis parameter file (e.g. a fitted one from scripts/campaign.py fit)'}
- arg: {name: controller_params, default: $(find-pkg-share fourwia_ftc)/config/controller.yaml, description: 'controller parameter file'}
- arg: {name: can_interface, default: udp_multicast, description: 'python-can interface (socketcan on a car)'}
- arg: {name: can_channel, default: 239.74.163.2, description: "python-can channel ('can0' on a car)"}
- arg: {name: can_port, default: '0', description: 'udp_multicast port; 0: the interface default'}
- arg: {name: executor, default: events, description: 'executor the nodes spin on: events (EventsExecutor) or single'}
- arg: {name: wire, default: cdr, description: 'message encoding in the nodes: cdr or rclpy'}
- arg: {name: profile_dir, default: '', description: 'folder for a cProfile of each node; empty: none'}
- arg: {name: profile_clock, default: cpu, description: 'profile clock: cpu or wall'}

# The vehicle, simulated: the plant on ROS (publishes the sensors, the truth and, in lockstep,
# the sim clock).
- node:
    pkg: fourwia_plant
    exec: plant_node
    name: plant_node
    namespace: $(var namespace)
    if: $(equals $(var vehicle) sim)
    param:
    - {name: scenario, value: $(var scenario), type: str}
    - {name: clock_mode, value: $(var clock), type: str}
    - {name: rate_hz, value: $(var rate_hz), type: float}
    - {name: faults, value: $(var faults), type: str}
    - {name: autostart, value: $(var autostart), type: bool}
    - {name: seed, value: $(var seed), type: int}
    - {name: mu, value: $(var mu), type: float}
    - {name: driver_lag_s, value: $(var driver_lag_s), type: float}
    - {name: duration_s, value: $(var duration_s), type: float}
    - {name: plant_tire, value: $(var plant_tire), type: str}
    - {name: sensor_faults, value: $(var sensor_faults), type: str}
    - {name: executor, value: $(var executor), type: str}
    - {name: wire, value: $(var wire), type: str}
    - {name: profile_dir, value: $(var profile_dir), type: str}
    - {name: profile_clock, value: $(var profile_clock), type: str}
    remap:
    - {from: /clock, to: $(var clock_topic)}

# The vehicle on CAN: the simulated vehicle ECU (the plant behind the DBC, realtime) ...
- node:
    pkg: fourwia_plant
    exec: can_vehicle
    name: can_vehicle
    namespace: $(var namespace)
    if: $(equals $(var vehicle) can)
    param:
    - {name: scenario, value: $(var scenario), type: str}
    - {name: clock_mode, value: $(var clock), type: str}
    - {name: rate_hz, value: $(var rate_hz), type: float}
    - {name: faults, value: $(var faults), type: str}
    - {name: autostart, value: $(var autostart), type: bool}
    - {name: seed, value: $(var seed), type: int}
    - {name: mu, value: $(var mu), type: float}
    - {name: driver_lag_s, value: $(var driver_lag_s), type: float}
    - {name: duration_s, value: $(var duration_s), type: float}
    - {name: plant_tire, value: $(var plant_tire), type: str}
    - {name: sensor_faults, value: $(var sensor_faults), type: str}
    - {name: interface, value: $(var can_interface), type: str}
    - {name: channel, value: $(var can_channel), type: str}
    - {name: port, value: $(var can_port), type: int}
    - {name: executor, value: $(var executor), type: str}
    - {name: wire, value: $(var wire), type: str}
    - {name: profile_dir, value: $(var profile_dir), type: str}
    - {name: profile_clock, value: $(var profile_clock), type: str}

# ... and the CAN bridge, the onboard side of the bus (publishes what the plant publishes).
- node:
    pkg: fourwia_can
    exec: can_bridge_node
    name: can_bridge_node
    namespace: $(var namespace)
    if: $(equals $(var vehicle) can)
    param:
    - from: $(var vehicle_params)
    - {name: interface, value: $(var can_interface), type: str}
    - {name: channel, value: $(var can_channel), type: str}
    - {name: port, value: $(var can_port), type: int}
    - {name: rate_hz, value: $(var rate_hz), type: float}
    - {name: vehicle.k0, value: $(var k0), type: float}
    - {name: autostart, value: $(var autostart), type: bool}
    - {name: executor, value: $(var executor), type: str}
    - {name: wire, value: $(var wire), type: str}
    - {name: profile_dir, value: $(var profile_dir), type: str}
    - {name: profile_clock, value: $(var profile_clock), type: str}

- node:
    pkg: fourwia_diagnosis
    exec: diagnosis_node
    name: diagnosis_node
    namespace: $(var namespace)
    param:
    - from: $(var vehicle_params)
    - from: $(var diagnosis_params)
    - {name: rate_hz, value: $(var rate_hz), type: float}
    - {name: use_sim_time, value: $(equals $(var clock) lockstep), type: bool}
    - {name: vehicle.k0, value: $(var k0), type: float}
    - {name: friction.known_mu, value: $(var known_mu), type: bool}
    - {name: friction.mu_known, value: $(var mu_known), type: float}
    - {name: autostart, value: $(var autostart), type: bool}
    - {name: executor, value: $(var executor), type: str}
    - {name: wire, value: $(var wire), type: str}
    - {name: profile_dir, value: $(var profile_dir), type: str}
    - {name: profile_clock, value: $(var profile_clock), type: str}
    remap:
    - {from: /clock, to: $(var clock_topic)}

- node:
    pkg: fourwia_ftc
    exec: controller_node
    name: controller_node
    namespace: $(var namespace)
    param:
    - from: $(var vehicle_params)
    - from: $(var controller_params)
    - {name: rate_hz, value: $(var rate_hz), type: float}
    - {name: use_sim_time, value: $(equals $(var clock) lockstep), type: bool}
    - {name: mode, value: $(var controller), type: str}
    - {name: path.feedback, value: $(var path_feedback), type: bool}
    - {name: vehicle.k0, value: $(var k0), type: float}
    - {name: constant_torque_nm, value: $(var constant_torque_nm), type: float}
    - {name: autostart, value: $(var autostart), type: bool}
    - {name: executor, value: $(var executor), type: str}
    - {name: wire, value: $(var wire), type: str}
    - {name: profile_dir, value: $(var profile_dir), type: str}
    - {name: profile_clock, value: $(var profile_clock), type: str}
    remap:
    - {from: /clock, to: $(var clock_topic)}
