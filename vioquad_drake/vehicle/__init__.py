"""Vehicle: the simulated quadrotor and its world. `SimVehicle` (MultibodyPlant, rotors with motor
lag, `BodyRateController`, `WindForce`, truth and status ports), `sensors.add_sensors` (the down
camera and stereo pair as rendered `RgbdSensor`s, the IMU with `ImuNoise`, camera faults through
`FaultyFrameSampler`), the world and the landing pad (`world.add_world`, `pad_motion`), the
render-only `RenderWorld` posed from a state, and rendering rigs for tests and benchmarks
(`RenderRig`, `PoseRenderer`); `QuadrotorRateModel` is the idealised rate model as a system.
"""
