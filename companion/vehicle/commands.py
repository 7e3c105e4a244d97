"""MAVLink commands with ACK matching, per-try timeouts, retries and three distinct outcomes.

The matcher for a command's COMMAND_ACK is registered *before* the command is sent, so an ACK that
comes back faster than the sender resumes is never lost. Rules (MAVLink command protocol):

- no ACK within `try_timeout_s`: resend, COMMAND_LONG with `confirmation` + 1, up to `tries` sends;
  then CommandTimeout;
- MAV_RESULT_IN_PROGRESS: the command runs; wait up to `in_progress_timeout_s` after each progress
  ACK for the final one, without resending (no final ACK then: CommandTimeout);
- MAV_RESULT_TEMPORARILY_REJECTED: wait `temporarily_rejected_delay_s`, then send again (a new
  command, confirmation 0), up to `temporarily_rejected_tries` times; then CommandRejected;
- MAV_RESULT_UNSUPPORTED: CommandUnsupported; any other result but ACCEPTED: CommandRejected
  carrying the MAV_RESULT.

MAVLink identifies an ACK only by command id, so two concurrent sends of the same command id are
serialized here (one in flight per command id); different commands may be in flight together.
Timeouts are wall-clock (asyncio) time: they measure the link, not the vehicle's simulated time.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from swarmcore.errors import CommandRejected, CommandTimeout, CommandUnsupported
from swarmcore.mavlink.codec import MAVLinkMessage, mavlink2

logger = logging.getLogger(__name__)

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_CANCELLED = 6

_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
    7: "COMMAND_LONG_ONLY",
    8: "COMMAND_INT_ONLY",
    9: "UNSUPPORTED_MAV_FRAME",
}


def result_name(result: int) -> str:
    """'DENIED' for 2, and so on; the number itself for results this table does not know."""
    return _RESULT_NAMES.get(result, str(result))


def command_name(command: int) -> str:
    """The MAV_CMD name of a command id, for logs and errors."""
    entry = mavlink2.enums.get("MAV_CMD", {}).get(command)
    return entry.name if entry is not None else str(command)


@dataclass(frozen=True, slots=True)
class CommandPolicy:
    """How hard to try a command. All durations in seconds of wall time."""

    try_timeout_s: float = 1.0
    tries: int = 3
    in_progress_timeout_s: float = 5.0
    temporarily_rejected_delay_s: float = 0.5
    temporarily_rejected_tries: int = 5

    def __post_init__(self) -> None:
        for name in ("try_timeout_s", "in_progress_timeout_s", "temporarily_rejected_delay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number of seconds, got {value}")
        if self.tries < 1 or self.temporarily_rejected_tries < 1:
            raise ValueError("tries and temporarily_rejected_tries must be at least 1")


@dataclass(frozen=True, slots=True)
class CommandAck:
    """The final, accepting COMMAND_ACK of a command, and how many sends it took."""

    command: int
    result: int
    result_param2: int
    sends: int


SendFn = Callable[[MAVLinkMessage], None]


def _params7(params: tuple[float, ...]) -> tuple[float, ...]:
    if len(params) > 7:
        raise ValueError(f"a MAVLink command has at most 7 parameters, got {len(params)}")
    return tuple(float(p) for p in params) + (0.0,) * (7 - len(params))


class CommandClient:
    """Sends COMMAND_LONG / COMMAND_INT to one vehicle and matches their COMMAND_ACKs.

    Feed every inbound COMMAND_ACK from the vehicle to `on_ack`; `send` is the link's send.
    """

    def __init__(
        self,
        send: SendFn,
        target_system: int,
        target_component: int = 1,
        *,
        own_system: int | None = None,
        policy: CommandPolicy | None = None,
    ) -> None:
        self._send = send
        self.target_system = target_system
        self.target_component = target_component
        self.own_system = own_system
        self.policy = policy or CommandPolicy()
        self._waiting: dict[int, asyncio.Queue[MAVLinkMessage]] = {}
        self._locks: dict[int, asyncio.Lock] = {}
        self.unmatched_acks = 0

    def on_ack(self, ack: MAVLinkMessage) -> None:
        """Deliver an inbound COMMAND_ACK to the command waiting for it (if any)."""
        target = getattr(ack, "target_system", 0)
        if self.own_system is not None and target not in (0, self.own_system):
            return
        queue = self._waiting.get(ack.command)
        if queue is None:
            self.unmatched_acks += 1
            logger.debug("COMMAND_ACK for %s with nothing waiting", command_name(ack.command))
            return
        queue.put_nowait(ack)

    async def command_long(
        self, command: int, *params: float, policy: CommandPolicy | None = None
    ) -> CommandAck:
        """Send a COMMAND_LONG (up to 7 params) until it is accepted; raise on any other outcome."""
        p = _params7(params)

        def build(confirmation: int) -> MAVLinkMessage:
            return mavlink2.MAVLink_command_long_message(
                self.target_system, self.target_component, command, min(confirmation, 255), *p
            )

        return await self._run(command, build, policy or self.policy)

    async def command_int(
        self,
        command: int,
        *,
        frame: int,
        param1: float = 0.0,
        param2: float = 0.0,
        param3: float = 0.0,
        param4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        policy: CommandPolicy | None = None,
    ) -> CommandAck:
        """Send a COMMAND_INT (x, y as degE7 or as the frame says) until accepted."""

        def build(confirmation: int) -> MAVLinkMessage:
            # COMMAND_INT has no confirmation field: a resend is the same message again.
            del confirmation
            return mavlink2.MAVLink_command_int_message(
                self.target_system, self.target_component, frame, command, 0, 0,
                float(param1), float(param2), float(param3), float(param4), int(x), int(y),
                float(z),
            )

        return await self._run(command, build, policy or self.policy)

    async def _run(
        self, command: int, build: Callable[[int], MAVLinkMessage], policy: CommandPolicy
    ) -> CommandAck:
        lock = self._locks.setdefault(command, asyncio.Lock())
        async with lock:
            queue: asyncio.Queue[MAVLinkMessage] = asyncio.Queue()
            self._waiting[command] = queue
            try:
                return await self._exchange(command, build, policy, queue)
            finally:
                del self._waiting[command]

    async def _exchange(
        self,
        command: int,
        build: Callable[[int], MAVLinkMessage],
        policy: CommandPolicy,
        queue: asyncio.Queue[MAVLinkMessage],
    ) -> CommandAck:
        name = command_name(command)
        sends = 0
        confirmation = 0
        timeouts = 0
        temp_rejections = 0
        while True:
            self._send(build(confirmation))
            sends += 1
            ack, in_progress = await self._await_final(queue, policy)
            if ack is None and in_progress:
                logger.warning("%s: in progress, then no final ACK in %.1f s",
                               name, policy.in_progress_timeout_s)
                raise CommandTimeout(command, sends)
            if ack is None:
                timeouts += 1
                if timeouts >= policy.tries:
                    logger.warning("%s: no COMMAND_ACK after %d tries", name, timeouts)
                    raise CommandTimeout(command, timeouts)
                confirmation += 1
                logger.info("%s: no ACK in %.2f s, resending (confirmation %d)",
                            name, policy.try_timeout_s, confirmation)
                continue
            result = int(ack.result)
            if result == MAV_RESULT_ACCEPTED:
                return CommandAck(command, result, int(getattr(ack, "result_param2", 0)), sends)
            if result == MAV_RESULT_TEMPORARILY_REJECTED:
                temp_rejections += 1
                if temp_rejections >= policy.temporarily_rejected_tries:
                    raise CommandRejected(command, result, f"{name} {result_name(result)}")
                logger.info("%s temporarily rejected, retrying in %.2f s",
                            name, policy.temporarily_rejected_delay_s)
                await asyncio.sleep(policy.temporarily_rejected_delay_s)
                confirmation = 0
                timeouts = 0
                continue
            if result == MAV_RESULT_UNSUPPORTED:
                raise CommandUnsupported(command, result, f"{name} {result_name(result)}")
            raise CommandRejected(command, result, f"{name} {result_name(result)}")

    async def _await_final(
        self, queue: asyncio.Queue[MAVLinkMessage], policy: CommandPolicy
    ) -> tuple[MAVLinkMessage | None, bool]:
        """The next ACK that is not IN_PROGRESS (or None when a wait runs out), and whether an
        IN_PROGRESS came first (then the command runs and must not be resent)."""
        wait_s = policy.try_timeout_s
        in_progress = False
        while True:
            try:
                async with asyncio.timeout(wait_s):
                    ack = await queue.get()
            except TimeoutError:
                return None, in_progress
            if int(ack.result) != MAV_RESULT_IN_PROGRESS:
                return ack, in_progress
            in_progress = True
            logger.debug("%s in progress (%d%%)", command_name(ack.command),
                         int(getattr(ack, "progress", 0)))
            wait_s = policy.in_progress_timeout_s
