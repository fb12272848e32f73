# ISOBUS tractor: J1939 Wheel-based Speed and Distance (PGN 0xFE48, any source address) -> odometry twist.
dbc: rover.dbc

outputs:
  odom:
    type: nav_msgs/msg/Odometry
    trigger: WheelBasedSpeedAndDistance
    frame_id: odom
    set:
      child_frame_id: base_link
      twist.covariance: {diagonal: [0.0025, 1.0e+6, 1.0e+6, 1.0e+6, 1.0e+6, 1.0e+6]}
    fields:
      twist.twist.linear.x:
        signal: WheelBasedSpeedAndDistance.WheelBasedMachineSpeed
        negate_if: {signal: WheelBasedSpeedAndDistance.WheelBasedMachineDirection, equals: Reverse}
