"""lfd-check-robot: a preflight of the real (or simulated) arm before lfd_controller is
given a stiff reference.

    lfd-check-robot            # with franka_ros2, the F/T driver and lfd_robot_adapter up

It reads ``lfd_robot_adapter``'s status (its topics, joint names, frames, payload),
waits (up to ``--wait`` s) for the first message on each of the arm's joint states, the
raw F/T stream and the adapter's ``franka/ee_pose`` and ``ft_sensor/wrench`` (discovery,
a node still starting), then listens to them for ``--duration`` s and prints what it sees on each
(publishers, QoS reliability, rate, frame, joint names) and one line per check:

- the streams are there, at a usable rate, from one publisher each (the rate a stream
  is sent at, from its header stamps: a best-effort reader that drops messages in this
  check does not make the stream look slow), and the adapter takes every joint state;
- the joint states carry the configured joint names;
- the adapter uses a tool calibration (not the URDF guess) and rejects no readings
  (frame id, NaN, saturation, stamps that do not pair);
- at rest, the compensated wrench reads ~0 (else the sensor frame, mounting, sign or
  calibration is wrong);
- the TCP pose is the forward kinematics of the joint states with the tool's TCP.

Exit status 0 when every check passes ("all green"), 1 otherwise, with what to fix.
"""
import argparse
import json
import sys
import time

import numpy as np

__all__ = ['main', 'evaluate', 'build_parser']

OK, WARN, FAIL = 'OK', 'WARN', 'FAIL'


def build_parser():
    ap = argparse.ArgumentParser(prog='lfd-check-robot', description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=3.0, help='[s] of listening')
    ap.add_argument('--wait', type=float, default=10.0,
                    help="[s] to wait for the adapter's status and for the first message on "
                    'each stream')
    ap.add_argument('--status-topic', default='adapter/status',
                    help="lfd_robot_adapter's status topic")
    ap.add_argument('--joint-states-topic', default=None,
                    help="default: the adapter's (else franka/joint_states)")
    ap.add_argument('--min-rate', type=float, default=500.0,
                    help='[Hz] least rate of the joint-state and F/T streams')
    ap.add_argument('--max-unpaired', type=float, default=0.02,
                    help='fraction of raw readings the adapter may leave unpaired (lost '
                    'joint states) before it counts as a problem')
    ap.add_argument('--rest-force', type=float, default=1.0,
                    help='[N] largest compensated force at rest')
    ap.add_argument('--rest-torque', type=float, default=0.1,
                    help='[Nm] largest compensated torque at rest')
    ap.add_argument('--rest-speed', type=float, default=0.01,
                    help='[rad/s] joint speed below which the arm counts as at rest')
    return ap


class _Stream:
    def __init__(self):
        self.clear()

    def clear(self):
        self.stamps, self.wall, self.frames, self.values, self.names = [], [], set(), [], None


class _Observer:
    """Subscribes (best effort: takes every publisher) and keeps what arrives."""

    def __init__(self):
        from lfd_ros.ros.background import BackgroundNode
        self.bg = BackgroundNode('lfd_check_robot')
        self.node, self.lock = self.bg.node, self.bg.lock
        self.spin_for, self.start, self.close = self.bg.spin_for, self.bg.start, self.bg.close
        self.status = None
        self.streams = {}

    def watch_status(self, topic):
        from std_msgs.msg import String
        from lfd_ros.ros import qos

        def cb(msg):
            with self.lock:
                try:
                    self.status = json.loads(msg.data)
                except ValueError:
                    pass
        self.node.create_subscription(String, topic, cb, qos.LATCHED)

    def watch(self, key, msg_type, topic, read):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        stream = self.streams[key] = _Stream()
        stream.topic = topic

        def cb(msg):
            st = msg.header.stamp
            with self.lock:
                stream.stamps.append(st.sec * 1_000_000_000 + st.nanosec)
                stream.wall.append(time.monotonic())
                stream.frames.add(msg.header.frame_id)
                read(stream, msg)
        self.node.create_subscription(msg_type, topic, cb,
                                      QoSProfile(depth=200,
                                                 reliability=ReliabilityPolicy.BEST_EFFORT))

    def publishers(self, topic):
        """[(node, reliability)] of the topic's publishers."""
        out = []
        for info in self.node.get_publishers_info_by_topic(topic):
            rel = info.qos_profile.reliability.name.lower()
            out.append((f'{info.node_namespace.rstrip("/")}/{info.node_name}', rel))
        return out


def _rate(stream):
    """Messages per second this check received (its own subscriber's count)."""
    if len(stream.wall) < 2:
        return 0.0
    return (len(stream.wall) - 1) / max(stream.wall[-1] - stream.wall[0], 1e-9)


def stamp_rate(stamps_ns):
    """The publisher's rate [Hz] from header stamps [ns]: 1 / the mean of the one-period
    gaps (positive gaps shorter than 1.5x their 10th percentile). A receiver that drops
    best-effort messages makes some gaps two or more periods long, never one shorter, so
    this is the rate the stream was sent at, not the rate a (Python) reader kept up with;
    0 with fewer than two distinct stamps."""
    gaps = np.diff(np.sort(np.asarray(stamps_ns, dtype=np.int64)))
    gaps = gaps[gaps > 0]
    if len(gaps) == 0:
        return 0.0
    one = gaps[gaps < 1.5 * np.percentile(gaps, 10)]
    return 1e9 / float(np.mean(one))


def evaluate(status, streams, publishers, args, fk=None):
    """The checks: a list of (level, text). ``streams``: key -> _Stream-like (stamps
    [ns], wall [s], frames, values, names), keys ``joints``, ``raw``, ``pose``,
    ``wrench``; ``publishers``: key -> [(node, reliability)]; ``fk(q) -> (p, quat)`` the
    TCP by forward kinematics (None: skipped)."""
    out = []
    if status is None:
        out.append((FAIL, f'no lfd_robot_adapter status on {args.status_topic}: start '
                    'lfd_robot_adapter (it publishes franka/ee_pose and ft_sensor/wrench)'))
    labels = {'joints': 'joint states', 'raw': 'raw F/T readings',
              'pose': 'TCP pose (adapter)', 'wrench': 'compensated wrench (adapter)'}
    fixes = {'joints': 'start franka_ros2 (joint_state_broadcaster) or set joint_states_topic',
             'raw': 'start the F/T sensor driver or set raw_wrench_topic',
             'pose': 'the adapter publishes it on every joint state: check the joint states',
             'wrench': 'the adapter publishes it for each paired raw reading: see its rejects'}
    for key, label in labels.items():
        s = streams.get(key)
        if s is None:
            continue
        pubs = publishers.get(key, [])
        rate, received = stamp_rate(s.stamps), _rate(s)
        if not s.stamps:
            waited = args.wait + args.duration
            out.append((FAIL, f'{label}: nothing on {s.topic} in {waited:g} s '
                        f'({len(pubs)} publisher(s)): {fixes[key]}'))
            continue
        level = OK if rate >= args.min_rate or key == 'pose' else FAIL
        if len(pubs) > 1:
            level = FAIL
        out.append((level, f'{label}: {s.topic}, {rate:.0f} Hz by its stamps (this check '
                    f'received {received:.0f}/s), frame {sorted(s.frames)}, publishers {pubs}'
                    + ('' if level == OK else f' (expected >= {args.min_rate:g} Hz from one '
                                                'publisher)')))
    # the adapter's own count of the joint states it took (one pose out for each): does
    # it keep up with the stream's rate?
    joints = streams.get('joints')
    if status is not None and joints is not None and joints.stamps and \
            'joint_states_hz' in status:
        sent, took = stamp_rate(joints.stamps), float(status['joint_states_hz'])
        level = OK if took >= 0.95 * sent else WARN
        out.append((level, f'adapter: took {took:.0f} joint states/s of the {sent:.0f} Hz '
                    'stream' + ('' if level == OK else ' (it falls behind: give it real-time '
                                                      'settings or a core)')))
    joints = streams.get('joints')
    if status is not None and joints is not None and joints.names is not None:
        missing = [n for n in status['expected_joint_names'] if n not in joints.names]
        if missing:
            out.append((FAIL, f'joint names: {missing} not in the joint states '
                        f'{list(joints.names)}: set the adapter\'s joint_names'))
        else:
            out.append((OK, f'joint names: {status["expected_joint_names"][0]}.. found'))
    if status is not None:
        if not status.get('calibrated'):
            out.append((FAIL, 'tool calibration: none loaded (the adapter guesses the URDF '
                        'payload with a zero offset): run lfd-ft-calibrate and set the '
                        "adapter's calibration_file"))
        else:
            out.append((OK, f'tool calibration: {status["mass_kg"]:.3f} kg from '
                        f'{status["payload_source"]}'))
        raw = streams.get('raw')
        expected = status.get('sensor_frame_id', '')
        if raw is not None and raw.frames and expected and expected not in raw.frames:
            out.append((FAIL, f'sensor frame: the readings are in {sorted(raw.frames)}, the '
                        f'adapter expects {expected!r} (sensor_frame_id): is it the sensor '
                        'you configured?'))
        rejects = {k: status.get(k, 0) for k in ('wrench_frame', 'wrench_non_finite',
                                                 'wrench_saturated', 'wrench_unpaired',
                                                 'joint_names', 'joint_non_finite')}
        bad = {k: v for k, v in rejects.items() if v}
        if bad:
            problems = status.get('problems', {})
            few = (bad.get('wrench_unpaired', 0)
                   <= args.max_unpaired * max(status.get('wrenches_in', 0), 1))
            out.append((WARN if set(bad) == {'wrench_unpaired'} and few
                        else FAIL, 'adapter rejects: ' + '; '.join(
                            f'{k} x{v} ({problems.get(k, "")})' for k, v in bad.items())))
    # at rest: the compensated wrench ~ 0
    wrench = streams.get('wrench')
    moving = None
    if joints is not None and joints.values:
        speeds = [v[1] for v in joints.values if v[1] is not None]
        moving = max(speeds) if speeds else None
    if wrench is not None and wrench.values:
        w = np.array(wrench.values)
        f_mean, t_mean = np.abs(w[:, :3].mean(axis=0)), np.abs(w[:, 3:].mean(axis=0))
        if moving is None or moving > args.rest_speed:
            out.append((WARN, 'at rest: not checked, the arm moves (hold it still, no '
                        'contact, and run again)'))
        elif f_mean.max() > args.rest_force or t_mean.max() > args.rest_torque:
            out.append((FAIL, f'at rest the compensated wrench reads '
                        f'{np.round(w[:, :3].mean(axis=0), 3).tolist()} N, '
                        f'{np.round(w[:, 3:].mean(axis=0), 4).tolist()} Nm (limits '
                        f'{args.rest_force:g} N / {args.rest_torque:g} Nm): the sensor frame, '
                        "mounting or sign (adapter's sensor_frame, sensor_mounting, "
                        'sensor_sign) or the calibration is wrong; touching nothing, '
                        'repeat lfd-ft-calibrate'))
        else:
            out.append((OK, f'at rest the compensated wrench reads |F| <= {f_mean.max():.3f} N, '
                        f'|tau| <= {t_mean.max():.4f} Nm'))
    # TCP pose against the forward kinematics of the joint states at the same stamps
    pose = streams.get('pose')
    if fk is not None and pose is not None and pose.values and joints is not None:
        by_stamp = dict(zip(joints.stamps, (v[0] for v in joints.values)))
        pairs = [(by_stamp[t], p) for t, p in zip(pose.stamps, pose.values) if t in by_stamp]
        if not pairs:
            out.append((WARN, 'TCP pose: no pose with the stamp of a joint state received'))
        else:
            from lfd_ros.core import quaternion as Q
            dp = dr = 0.0
            for q, (p, quat) in pairs[-50:]:
                p_fk, q_fk = fk(q)
                dp = max(dp, float(np.linalg.norm(p - p_fk)))
                dr = max(dr, float(Q.rotation_angle(quat, q_fk)))
            level = OK if dp < 1e-4 and dr < 1e-3 else FAIL
            out.append((level, f'TCP pose vs forward kinematics of the joint states: '
                        f'{dp * 1e3:.3f} mm, {dr:.4f} rad over {min(len(pairs), 50)} poses'
                        + ('' if level == OK else ': the adapter\'s tool, the joint order '
                           'or the model does not match the arm')))
    return out


def main(argv=None):
    args = build_parser().parse_args(argv)
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    from lfd_ros.ros.conversions import pose_from_msg, wrench_from_msg
    obs = _Observer()
    try:
        obs.watch_status(args.status_topic)
        obs.spin_for(args.wait, lambda: obs.status is not None)
        status = obs.status
        names = status['expected_joint_names'] if status else None

        def read_joints(stream, msg):
            stream.names = list(msg.name)
            idx = [stream.names.index(n) for n in names] if names and all(
                n in stream.names for n in names) else None
            q = np.asarray(msg.position, float)[idx] if idx is not None else None
            speed = (float(np.max(np.abs(msg.velocity))) if len(msg.velocity) else None)
            if q is not None:
                stream.values.append((q, speed))

        def read_pose(stream, msg):
            try:
                stream.values.append(pose_from_msg(msg))
            except ValueError:
                pass

        def read_wrench(stream, msg):
            try:
                stream.values.append(wrench_from_msg(msg))
            except ValueError:
                pass

        js_topic = args.joint_states_topic or (status or {}).get('joint_states_topic',
                                                                 'franka/joint_states')
        topics = {'joints': (JointState, js_topic, read_joints)}
        if status:
            topics.update(raw=(WrenchStamped, status['raw_wrench_topic'], lambda s, m: None),
                          pose=(PoseStamped, status['pose_topic'], read_pose),
                          wrench=(WrenchStamped, status['wrench_topic'], read_wrench))
        for key, (mtype, topic, read) in topics.items():
            obs.watch(key, mtype, topic, read)
        obs.start()
        # measure from the first message of every stream on: a subscription just created
        # or a node just started is not a missing stream
        t_wait = time.monotonic() + args.wait
        while time.monotonic() < t_wait:
            with obs.lock:
                if all(s.stamps for s in obs.streams.values()):
                    break
            time.sleep(0.05)
        with obs.lock:
            for s in obs.streams.values():
                s.clear()
        time.sleep(args.duration)
        with obs.lock:
            status = obs.status or status
            publishers = {key: obs.publishers(obs.streams[key].topic) for key in topics}
            fk = None
            if status:
                from lfd_ros.core.robot_model import RobotModel
                rm = RobotModel(status['tool'])
                fk = rm.tcp_pose
            results = evaluate(status, obs.streams, publishers, args, fk)
    finally:
        obs.close()
    if status:
        print(f"lfd_robot_adapter: tool {status['tool']}, payload {status['mass_kg']:.3f} kg "
              f"({status['payload_source']}), sensor frame {status['sensor_frame']} "
              f"mounting {status['sensor_mounting']}, sign {status['sensor_sign']}")
    for level, text in results:
        print(f'[{level:>4}] {text}')
    failed = [t for lv, t in results if lv == FAIL]
    if failed:
        print(f'NOT READY: {len(failed)} problem(s) above; fix them before lfd_controller is '
              'given a stiff reference.')
        return 1
    print('all green' + (' (with warnings)' if any(lv == WARN for lv, _ in results) else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
