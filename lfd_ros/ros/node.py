"""The one ``main`` of every lfd_ros node: start, spin, stop on SIGINT/SIGTERM, clean up.

    def main(args=None):
        run_node(ControllerNode, args)

:func:`run_node` initialises rclpy, builds the node (a ValueError -- a bad parameter --
is one log line and exit status 2), spins it until SIGINT, SIGTERM or an rclpy shutdown,
and then shuts the executor down, calls the node's ``on_exit()``, destroys the node and
shuts rclpy down. A node takes part through optional methods:

``on_start()``
    called once before spinning (e.g. the demonstrator's automatic session);
``run(executor, should_stop)``
    the node spins itself on this thread (lfd_sim's realtime stepping loop,
    lfd_controller's tick thread), calling ``should_stop()`` often; else the runner
    spins ``executor.spin_once(0.1)`` in a loop (:func:`spin_until`);
``begin_stop(reason)``
    a stop that needs the executor (lfd_recorder closes its bag after draining the
    queue): called at the first signal, which returns an object with ``done()``; the
    node keeps spinning until it is done, or until a second signal;
``on_exit()``
    last work with the node still there (final statistics, closing files).

Signals: rclpy's own handlers are not installed. A KeyboardInterrupt raised inside the
EventsExecutor's C++ dispatch aborts the process (pybind11 terminate) before anything in
``finally`` runs, so the handlers here only set a flag, which the spin loop checks. The
first signal asks the node to stop; the next one (for a node without ``begin_stop``, the
first already) puts the default handlers back, so a further signal ends a node whose
callback hangs at once.

Executors: ``'events'`` (rclpy's EventsExecutor, the default: the 1 kHz nodes and those
that take 1 kHz streams), ``'single'`` (SingleThreadedExecutor: coroutine callbacks;
none of the nodes needs them now) or ``'multi'`` (MultiThreadedExecutor: long
callbacks in reentrant groups, lfd_learner).
"""
import signal

__all__ = ['run_node', 'spin_until', 'create_node_or_exit', 'EXECUTORS']

EXECUTORS = ('events', 'single', 'multi')


def create_node_or_exit(factory, name):
    """``factory()``; a ValueError (a bad parameter at start-up) is logged as one line and
    ends the process with status 2, without a traceback."""
    try:
        return factory()
    except ValueError as exc:
        from rclpy.logging import get_logger
        get_logger(name).fatal(f'cannot start: {exc}')
        raise SystemExit(2) from None


def spin_until(executor, should_stop, period=0.1, check_every=50):
    """``executor.spin_once(period)`` until ``should_stop()`` or the context ends.

    The context is checked every ``check_every`` events (``rclpy.ok()`` takes a lock, a
    cost worth skipping at 1 kHz). ``EventsExecutor.spin()`` of the PyPI rclpy build
    dispatches nothing and ignores signals; a ``spin_once`` loop does both.
    """
    context = executor.context
    k = 0
    while not should_stop():
        k += 1
        if k % check_every == 0 and not context.ok():
            break
        executor.spin_once(timeout_sec=period)


def _make_executor(kind, threads):
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    if kind == 'multi':
        from rclpy.executors import MultiThreadedExecutor
        return MultiThreadedExecutor(num_threads=threads)
    raise ValueError(f'executor {kind!r}: expected one of {", ".join(EXECUTORS)}')


class _Stop:
    """The stop state of a running node: the signals received and the pending stop."""

    def __init__(self):
        self.signals = []
        self.node = None
        self.pending = None          # begin_stop's result, once asked

    def graceful(self):
        return self.node is not None and hasattr(self.node, 'begin_stop')

    def on_signal(self, signum, frame):
        self.signals.append(signum)
        if len(self.signals) > 1 or not self.graceful():
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, signal.SIG_DFL)

    def __call__(self):
        """should_stop(): cheap while no signal came (lfd_sim calls it every step)."""
        if not self.signals:
            return False
        if len(self.signals) > 1 or not self.graceful():
            return True
        if self.pending is None:
            self.pending = self.node.begin_stop(
                f'{signal.Signals(self.signals[0]).name} received')
            if self.pending is None:
                return True
        return self.pending.done()


def run_node(factory, args=None, *, name=None, executor='events', threads=3):
    """Run a node as a process's main (see the module docstring).

    Parameters
    ----------
    factory : callable
        Builds the node (its class); called after ``rclpy.init``.
    args : list of str, optional
        Command line (``--ros-args ...``); default ``sys.argv``.
    name : str, optional
        Logger name for a failed start (default: ``factory.NODE``, else its name).
    executor : {'events', 'single', 'multi'}
    threads : int
        Threads of the ``'multi'`` executor.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    name = name or getattr(factory, 'NODE', None) or getattr(factory, '__name__', 'node')
    stop = _Stop()
    old = {s: signal.signal(s, stop.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = ex = None
    try:
        node = stop.node = create_node_or_exit(factory, name)
        ex = _make_executor(executor, threads)
        ex.add_node(node)
        on_start = getattr(node, 'on_start', None)
        if on_start is not None:
            on_start()
        run = getattr(node, 'run', None)
        if run is not None:
            run(ex, stop)
        else:
            spin_until(ex, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if ex is not None:
            try:
                ex.shutdown(timeout_sec=1.0)
            except Exception:  # noqa: BLE001 - the context may be gone already
                pass
        if node is not None:
            on_exit = getattr(node, 'on_exit', None)
            if on_exit is not None:
                try:
                    on_exit()
                except Exception as exc:  # noqa: BLE001 - never lose the shutdown
                    print(f'{name}: on exit: {exc!r}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in old.items():
            if signal.getsignal(s) == stop.on_signal:
                signal.signal(s, handler)
