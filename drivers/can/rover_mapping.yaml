# Rover CAN <-> ROS 2 messages for the agrigraph UGV (drivers/can/rover.dbc). Format: docs/can.md.
dbc: rover.dbc

integrity:
  algorithm: crc8_sae_j1850
  counter: Counter
  checksum: Checksum
  messages: [MotionCommand, EStopCommand, SystemStatus, MotionFeedback, OdometryFeedback]

outputs:
  odom:
    type: nav_msgs/msg/Odometry
    trigger: OdometryFeedback
    frame_id: odom
    set:
      child_frame_id: base_link
      pose.covariance: {diagonal: [0.0004, 0.0004, 1.0e+6, 1.0e+6, 1.0e+6, 0.0025]}
      twist.covariance: {diagonal: [0.0004, 1.0e+6, 1.0e+6, 1.0e+6, 1.0e+6, 0.0009]}
    fields:
      twist.twist.linear.x: MotionFeedback.LinearVelocity
      twist.twist.angular.z: MotionFeedback.AngularVelocity
    dead_reckoning: {distance: OdometryFeedback.Distance, heading: OdometryFeedback.Heading}
  joint_states:
    type: sensor_msgs/msg/JointState
    trigger: WheelSpeedFeedback
    frame_id: base_link
    set:
      name: [wheel_fl, wheel_fr, wheel_rl, wheel_rr, steer_fl, steer_fr]
    fields:
      # wheel speeds in rad/s (wheel radius 0.3 m), steering angles as positions
      velocity:
        - {signal: WheelSpeedFeedback.WheelSpeedFL, scale: 3.3333333333}
        - {signal: WheelSpeedFeedback.WheelSpeedFR, scale: 3.3333333333}
        - {signal: WheelSpeedFeedback.WheelSpeedRL, scale: 3.3333333333}
        - {signal: WheelSpeedFeedback.WheelSpeedRR, scale: 3.3333333333}
        - 0.0
        - 0.0
      position: [0.0, 0.0, 0.0, 0.0, SteeringFeedback.SteeringAngleFL, SteeringFeedback.SteeringAngleFR]
  battery:
    type: sensor_msgs/msg/BatteryState
    trigger: BatteryStatus
    frame_id: base_link
    set: {present: true, power_supply_technology: 2}
    fields:
      voltage: BatteryStatus.Voltage
      current: BatteryStatus.Current
      temperature: BatteryStatus.Temperature
      percentage: {signal: BatteryStatus.StateOfCharge, scale: 0.01}
  diagnostics:
    type: diagnostic_msgs/msg/DiagnosticArray
    trigger: SystemStatus
    status:
      name: rover/system
      hardware_id: rover
      level: {signal: SystemStatus.VehicleState, map: {Normal: 0, EStop: 2, Fault: 2}}
      values: [SystemStatus.VehicleState, SystemStatus.ControlMode, SystemStatus.BatteryVoltage,
               SystemStatus.ErrorCode]

inputs:
  cmd_vel:
    type: geometry_msgs/msg/TwistStamped
    message: MotionCommand
    signals: {LinearVelocity: twist.linear.x, AngularVelocity: twist.angular.z}
    watchdog_s: 0.25
    safe: {LinearVelocity: 0.0, AngularVelocity: 0.0}
  estop:
    type: std_msgs/msg/Bool
    message: EStopCommand
    signals: {EStopRequest: data, ClearFault: 0}
