# The paper's Fig. 3 viscous actuator: 12 x 4 cm L0WS shell, 0.96 Pa s
# silicone oil, 0.6 kg load, 6 kV square wave with polarity reversal.
/**:
  ros__parameters:
    joint_name: hasel
    width: 0.12                    # m
    length: 0.04                   # m
    film_thickness: 20.3e-6        # m (L0WS)
    relative_permittivity: 3.5     # L0WS
    viscosity: 0.96                # Pa s
    load_mass: 0.6                 # kg
    eta: 2.85
    gravity: 9.81                  # m/s^2
    amplitude: 6000.0              # V
    waveform: square
    frequency: 0.25                # Hz: 2 s per phase, > 3 t_F
    duty_cycle: 0.5
    polarity_reversal: true
    cycles: 0                      # 0 = forever
    start_delay: 0.5               # s
    max_voltage: 10000.0           # V
    command_timeout: 0.5           # s
    publish_rate: 1000.0           # Hz: voltage_command (open loop)
    # strain control in the plant's loop (control_mode: strain; the command node's
    # mode: closed_loop sends it the setpoints): gains of control.feedback.autotune(),
    # doc/control_tuning.md
    proportional_gain: 2.0
    integral_gain: 97.8         # 1/s
    derivative_gain: 0.0       # s
    minimum_move_time: 0.3         # s: shortest move: tolerates a model 20 % less viscous
