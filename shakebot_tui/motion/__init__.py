"""motion: ground motions -> trajectories -> exact step schedules (pure maths, no I/O but file reading).

trajectory.Trajectory, pulses (cosine_pulse, half_cosine, point_to_point), records (read_record),
processing (record_trajectory, fit_record), envelope (check_envelope, start_position_for,
fit_scale), stepgen (generate_steps, stepped_position, max_step_error_m), request (MotionRequest,
SpecimenInfo), plan (plan_motion -> Plan: the one planner every caller uses).
"""
