"""The stage protocol of `svm-stage`, for stage processes written in Python.

A stage process, whatever its language, is started by the supervisor with
`--prefix P --domain D --backend B [--iceoryx2-config FILE] [--start standby]` and must:

* open every topic with the settings `svm-stage` uses (`ports.rs`, `open_topic`): a
  publish-subscribe service with a subscriber buffer of 2 for payloads over 64 KiB and 16
  otherwise, history 1, safe overflow, at most 4 publishers, 8 subscribers and 16 nodes, plus
  an event service `<topic>/event` (4 notifiers, 8 listeners, 16 nodes) that every publisher
  notifies after each send, so that subscribers block on it instead of polling;
* publish a `StageHealth` heartbeat on `<prefix>/<stage>/health` every 0.2 s, in standby too;
* obey `StageControl` on `<prefix>/<stage>/control` addressed to its pid (activate, standby);
* stop cleanly on SIGTERM or SIGINT (the supervisor sends SIGTERM, and the kernel sends it
  when the supervisor dies: the supervisor sets `PR_SET_PDEATHSIG` on every child).

[`Stage`] does all of that; a stage's own code registers inputs and intervals and is called
from one `WaitSet` loop that never polls.
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Generic, Optional, TypeVar

import iceoryx2 as iox

from .clock import monotonic_ns
from .messages import StageCommand, StageControl, StageHealth, StageState, is_large

log = logging.getLogger("svm_hw")

T = TypeVar("T", bound=ctypes.Structure)

HEARTBEAT_PERIOD_S = 0.2
DEFAULT_PREFIX = "svm"


class StageError(RuntimeError):
    """A stage could not start, open a port, send or wait; the message names the service."""


@dataclass(frozen=True)
class StageArgs:
    """The options every stage takes from the supervisor (`svm_stage::StageArgs`)."""

    stage: str
    backend: str
    prefix: str = DEFAULT_PREFIX
    domain: str = ""
    iceoryx2_config: Optional[str] = None
    start: str = "active"

    @staticmethod
    def add_to(parser: argparse.ArgumentParser, default_backend: str) -> None:
        parser.add_argument("--backend", default=default_backend)
        parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="service-name prefix")
        parser.add_argument("--domain", default="", help="iceoryx2 domain (file prefix)")
        parser.add_argument("--iceoryx2-config", default=None, help="iceoryx2 config (TOML)")
        parser.add_argument("--start", choices=["active", "standby"], default="active")

    @staticmethod
    def from_namespace(stage: str, ns: argparse.Namespace) -> "StageArgs":
        return StageArgs(
            stage=stage,
            backend=ns.backend,
            prefix=ns.prefix.rstrip("/"),
            domain=ns.domain,
            iceoryx2_config=ns.iceoryx2_config,
            start=ns.start,
        )


def service_name(prefix: str, topic: str) -> str:
    """`<prefix>/<topic>`, as `shm_types::ServiceNames`."""
    return f"{prefix}/{topic}"


def event_for(service: str) -> str:
    """The event service that wakes `service`'s subscribers (`ServiceNames::event_for`)."""
    return f"{service}/event"


def _iceoryx_config(args: StageArgs) -> "iox.config.Config":
    if args.iceoryx2_config:
        if not os.path.isfile(args.iceoryx2_config):
            raise StageError(f"iceoryx2 config file `{args.iceoryx2_config}`: no such file")
        try:
            config = iox.config.from_file(iox.FilePath.new(args.iceoryx2_config))
        except Exception as e:  # the bindings raise their own types
            raise StageError(f"iceoryx2 config file `{args.iceoryx2_config}`: {e}") from e
    else:
        config = iox.config.default()
    if args.domain:
        # `global_cfg` is a view into `config`: setting its prefix sets the config's.
        config.global_cfg.prefix = iox.FileName.new(args.domain)
    return config


class Output(Generic[T]):
    """A publisher that writes samples in place into loaned shared memory and notifies."""

    def __init__(self, publisher: "iox.Publisher", notifier: "iox.Notifier", service: str,
                 payload: type[T], active: Callable[[], bool]) -> None:
        self._publisher = publisher
        self._notifier = notifier
        self.service = service
        self._payload = payload
        self._active = active

    def publish(self, fill: Callable[[T], None]) -> None:
        """Loans a sample, zeroes it, lets `fill` write it in place, sends it and notifies. In
        standby nothing is sent (the stage still does its work)."""
        if not self._active():
            return
        try:
            sample = self._publisher.loan_uninit()
            pointer = sample.payload()
            ctypes.memset(pointer, 0, ctypes.sizeof(self._payload))
            fill(pointer.contents)
            sample.assume_init().send()
            self._notifier.notify()
        except Exception as e:
            raise StageError(f"cannot publish on `{self.service}`: {e}") from e

    def update_connections(self) -> None:
        """Delivers the history to subscribers that joined since the last send."""
        try:
            self._publisher.update_connections()
        except Exception:  # retried on the next heartbeat
            pass


class Input(Generic[T]):
    """A subscriber with the listener its publishers notify."""

    def __init__(self, subscriber: "iox.Subscriber", listener: "iox.Listener", service: str,
                 payload: type[T]) -> None:
        self._subscriber = subscriber
        self.listener = listener
        self.service = service
        self._payload = payload
        self.skipped = 0

    def _receive(self) -> Any:
        try:
            return self._subscriber.receive()
        except Exception as e:
            raise StageError(f"cannot receive from `{self.service}`: {e}") from e

    def _copy(self, sample: Any) -> T:
        value = self._payload()
        ctypes.memmove(ctypes.addressof(value), sample.payload(), ctypes.sizeof(self._payload))
        return value

    def drain(self) -> list[T]:
        """Every waiting sample, oldest first, copied out of shared memory."""
        out: list[T] = []
        while (sample := self._receive()) is not None:
            out.append(self._copy(sample))
        return out

    def latest(self) -> Optional[T]:
        """The newest waiting sample, copied out of shared memory; older ones are released
        uncopied and counted in `skipped`."""
        newest = None
        while (sample := self._receive()) is not None:
            if newest is not None:
                self.skipped += 1
            newest = sample
        return None if newest is None else self._copy(newest)

    def has_samples(self) -> bool:
        try:
            return bool(self._subscriber.has_samples())
        except Exception as e:
            raise StageError(f"cannot receive from `{self.service}`: {e}") from e

    def discard(self) -> None:
        """Releases every waiting sample uncopied, counted in `skipped`."""
        while self._receive() is not None:
            self.skipped += 1

    def consume_events(self) -> None:
        try:
            self.listener.try_wait()
        except Exception as e:
            raise StageError(f"cannot wait on `{event_for(self.service)}`: {e}") from e


class Stage:
    """A running stage: node, heartbeat, the supervisor's control input, and the loop."""

    def __init__(self, args: StageArgs) -> None:
        self.args = args
        self.pid = os.getpid()
        self._active = args.start == "active"
        self._stop = threading.Event()
        self._stop_reason = ""
        self._outputs: list[Output] = []
        self._inputs: list[Input] = []
        self.processed = 0
        self.last_sequence = 0
        # Items the stage refused; what its inputs skip for newer ones is added in `dropped`.
        self.refused = 0
        self.wakes = 0
        self._times_us: list[float] = []
        iox.set_log_level_from_env_or(iox.LogLevel.Warn)
        self.config = _iceoryx_config(args)
        try:
            # The stage handles SIGTERM/SIGINT itself (install_signal_handlers); iceoryx2's
            # handlers would replace Python's.
            self.node = (
                iox.NodeBuilder.new()
                .name(iox.NodeName.new(f"{args.prefix}-{args.stage}"))
                .config(self.config)
                .signal_handling_mode(iox.SignalHandlingMode.Disabled)
                .create(iox.ServiceType.Ipc)
            )
        except Exception as e:
            raise StageError(f"cannot create the iceoryx2 node of stage `{args.stage}`: {e}") from e
        try:
            self.node.try_cleanup_dead_nodes()
        except Exception:  # best effort, as clean_dead_nodes in Rust
            pass
        self.health = self._make_output(self.name(f"{args.stage}/health"), StageHealth,
                                        lambda: True)
        self.control = self.input(self.name(f"{args.stage}/control"), StageControl)
        if not self._active:
            log.info("starting in standby: publishing nothing until activated")

    def name(self, topic: str) -> str:
        return service_name(self.args.prefix, topic)

    def _open(self, service: str, payload: type[T]) -> tuple[Any, Any]:
        buffer = 2 if is_large(payload) else 16
        try:
            topic = (
                self.node.service_builder(iox.ServiceName.new(service))
                .publish_subscribe(payload)
                .subscriber_max_buffer_size(buffer)
                .history_size(1)
                .enable_safe_overflow(True)
                .max_publishers(4)
                .max_subscribers(8)
                .max_nodes(16)
                .open_or_create()
            )
        except Exception as e:
            raise StageError(f"cannot open service `{service}`: {e}") from e
        event_service = event_for(service)
        try:
            event = (
                self.node.service_builder(iox.ServiceName.new(event_service))
                .event()
                .max_notifiers(4)
                .max_listeners(8)
                .max_nodes(16)
                .open_or_create()
            )
        except Exception as e:
            raise StageError(f"cannot open service `{event_service}`: {e}") from e
        return topic, event

    def _make_output(self, service: str, payload: type[T],
                     active: Callable[[], bool]) -> Output[T]:
        topic, event = self._open(service, payload)
        try:
            publisher = topic.publisher_builder().create()
            notifier = event.notifier_builder().create()
        except Exception as e:
            raise StageError(f"cannot create a port on `{service}`: {e}") from e
        return Output(publisher, notifier, service, payload, active)

    def output(self, service: str, payload: type[T]) -> Output[T]:
        """A publisher on `service` that sends only while the instance is active."""
        out = self._make_output(service, payload, lambda: self._active)
        self._outputs.append(out)
        return out

    def input(self, service: str, payload: type[T]) -> Input[T]:
        """A subscriber on `service`."""
        topic, event = self._open(service, payload)
        try:
            subscriber = topic.subscriber_builder().create()
            listener = event.listener_builder().create()
        except Exception as e:
            raise StageError(f"cannot create a port on `{service}`: {e}") from e
        inp = Input(subscriber, listener, service, payload)
        self._inputs.append(inp)
        return inp

    # --- statistics and heartbeat ---------------------------------------------------------

    def record(self, started_s: float, sequence: int, items: int = 1) -> None:
        """Records one handler's processing for the heartbeat."""
        self._times_us.append((time.perf_counter() - started_s) * 1e6)
        del self._times_us[:-256]
        self.processed += items
        self.last_sequence = sequence

    @property
    def dropped(self) -> int:
        """Items refused, plus those every input skipped for newer ones."""
        return self.refused + sum(i.skipped for i in self._inputs)

    def heartbeat(self) -> None:
        times = sorted(self._times_us)

        def percentile(q: float) -> float:
            return times[min(len(times) - 1, int(q * len(times)))] if times else 0.0

        state = StageState.RUNNING if self._active else StageState.STANDBY

        def fill(h: StageHealth) -> None:
            h.stamp_ns = monotonic_ns()
            h.stage.set(self.args.stage)
            h.backend.set(self.args.backend)
            h.pid = self.pid
            h.state = int(state)
            h.last_sequence = self.last_sequence
            h.processed = self.processed
            h.dropped = self.dropped
            h.processing_p50_us = percentile(0.5)
            h.processing_p99_us = percentile(0.99)
            h.wakes = self.wakes

        self.health.publish(fill)

    def _on_control(self) -> None:
        before = self._active
        for command in self.control.drain():
            if command.pid != self.pid:
                continue
            if command.command == StageCommand.ACTIVATE:
                self._active = True
            elif command.command == StageCommand.STANDBY:
                self._active = False
            else:
                log.warning("control command %d ignored", command.command)
        if self._active != before:
            log.info("activated: publishing" if self._active else "standby: publishing nothing")
            self.heartbeat()

    # --- lifecycle -------------------------------------------------------------------------

    def install_signal_handlers(self) -> None:
        """SIGTERM and SIGINT end the loop. Call again after a library replaced them
        (`stretch_body`'s `Robot.startup` installs its own)."""

        def on_signal(signum: int, _frame: object) -> None:
            self.request_stop(signal.Signals(signum).name)

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)

    def request_stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop.set()

    def wait_stop(self, seconds: float) -> bool:
        """Sleeps `seconds`, or less if a stop is requested meanwhile (an Event: no polling).
        True when stopping."""
        return self._stop.wait(seconds)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def run(self, inputs: list[tuple[Input, Callable[[], None]]],
            ticks: list[tuple[float, Callable[[], None]]]) -> str:
        """Runs until a signal or `request_stop`: each input's handler when its publishers
        notify, each tick's handler every period, the heartbeat every 0.2 s. Returns why it
        stopped. An exception of a handler ends the loop and propagates."""
        try:
            waitset = (
                iox.WaitSetBuilder.new()
                .signal_handling_mode(iox.SignalHandlingMode.Disabled)
                .create(iox.ServiceType.Ipc)
            )
        except Exception as e:
            raise StageError(f"the stage's WaitSet failed: {e}") from e
        guards = []
        # What each attachment wakes: an input's events are consumed before its handler runs.
        wakes: dict[Any, Callable[[], None]] = {}
        for inp, handler in [(self.control, self._on_control), *inputs]:
            guard = waitset.attach_notification(inp.listener)
            guards.append(guard)
            wakes[iox.WaitSetAttachmentId.from_guard(guard)] = _after_events(inp, handler)
        for period, handler in [(HEARTBEAT_PERIOD_S, self._on_heartbeat), *ticks]:
            guard = waitset.attach_interval(iox.Duration.from_secs_f64(period))
            guards.append(guard)
            wakes[iox.WaitSetAttachmentId.from_guard(guard)] = handler
        self.heartbeat()
        while not self._stop.is_set():
            try:
                attachments, _result = waitset.wait_and_process()
            except Exception as e:
                raise StageError(f"the stage's WaitSet failed: {e}") from e
            # A signal interrupts the wait; its handler has set the flag by now.
            for attachment in attachments:
                wake = wakes.get(attachment)
                if wake is not None:
                    self.wakes += 1
                    wake()
                if self._stop.is_set():
                    break
        del guards
        return self._stop_reason

    def _on_heartbeat(self) -> None:
        for out in self._outputs:
            out.update_connections()
        self.heartbeat()


def _after_events(inp: Input, handler: Callable[[], None]) -> Callable[[], None]:
    def wake() -> None:
        inp.consume_events()
        handler()

    return wake


def check_ranges(checks: list[tuple[str, float, float, float]]) -> bool:
    """Whether every `(flag, value, lowest, highest)` holds; the first that does not is said
    on stderr."""
    for flag, value, lo, hi in checks:
        if not (lo <= value <= hi):
            print(f"error: {flag} {value} must lie in [{lo}, {hi}]", file=sys.stderr)
            return False
    return True


def set_parent_death_signal() -> None:
    """Asks the kernel for SIGTERM when the parent dies (the supervisor does this for its
    children already; a stage started by hand gets it too, harmlessly)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)
    except OSError:
        pass


def check_backend(backend: str, expected: str, stage: str) -> bool:
    """Whether this program runs `backend`; if not, says so on stderr (the supervisor reports
    the line)."""
    if backend == expected:
        return True
    print(f"error: unknown {stage} backend `{backend}`; this program runs: {expected}",
          file=sys.stderr)
    return False


def setup_logging() -> None:
    """Log lines to stderr, as the Rust stages' tracing output (the supervisor prefixes them)."""
    level = os.environ.get("SVM_LOG", "INFO").upper()
    logging.basicConfig(stream=sys.stderr, level=getattr(logging, level, logging.INFO),
                        format="%(levelname)s %(message)s")
