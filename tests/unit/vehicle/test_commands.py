"""Command retry and outcomes against a fake peer that answers (or not) as scripted."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest

from companion.vehicle.commands import CommandClient, CommandPolicy
from swarmcore.errors import CommandRejected, CommandTimeout, CommandUnsupported
from swarmcore.mavlink import MAVLinkMessage, mavlink2

ARM = 400
FAST = CommandPolicy(try_timeout_s=0.05, tries=3, in_progress_timeout_s=0.3,
                     temporarily_rejected_delay_s=0.02, temporarily_rejected_tries=3)


def ack(command: int, result: int, target_system: int = 1) -> MAVLinkMessage:
    return mavlink2.MAVLink_command_ack_message(command, result, 0, 0, target_system, 191)


class FakePeer:
    """Records what is sent; `script` maps the n-th send (0-based) to a reply plan.

    A reply plan is a list of (delay_s, result); delay 0 answers synchronously inside `send`,
    before the sender has resumed (the matcher must already be registered).
    """

    def __init__(self, script: dict[int, list[tuple[float, int]]]) -> None:
        self.script = script
        self.sent: list[MAVLinkMessage] = []
        self.client: CommandClient | None = None
        self.tasks: list[asyncio.Task[None]] = []

    def send(self, msg: MAVLinkMessage) -> None:
        n = len(self.sent)
        self.sent.append(msg)
        for delay_s, result in self.script.get(n, []):
            self._reply(msg.command, result, delay_s)

    def _reply(self, command: int, result: int, delay_s: float) -> None:
        assert self.client is not None
        if delay_s == 0.0:
            self.client.on_ack(ack(command, result))
            return

        async def later() -> None:
            await asyncio.sleep(delay_s)
            assert self.client is not None
            self.client.on_ack(ack(command, result))

        self.tasks.append(asyncio.get_running_loop().create_task(later()))


def make(script: dict[int, list[tuple[float, int]]]) -> tuple[CommandClient, FakePeer]:
    peer = FakePeer(script)
    client = CommandClient(peer.send, target_system=1, target_component=1, own_system=1,
                           policy=FAST)
    peer.client = client
    return client, peer


async def finish(peer: FakePeer) -> None:
    for task in peer.tasks:
        task.cancel()
    await asyncio.gather(*peer.tasks, return_exceptions=True)


async def test_accepted_first_try_even_when_ack_comes_inside_send() -> None:
    client, peer = make({0: [(0.0, 0)]})
    result = await client.command_long(ARM, 1.0)
    assert result.sends == 1 and result.result == 0
    assert peer.sent[0].confirmation == 0 and peer.sent[0].param1 == 1.0
    await finish(peer)


async def test_lost_ack_is_resent_with_confirmation_incremented() -> None:
    client, peer = make({1: [(0.01, 0)]})
    result = await client.command_long(ARM, 1.0)
    assert result.sends == 2
    assert [m.confirmation for m in peer.sent] == [0, 1]
    await finish(peer)


async def test_no_ack_ever_is_a_timeout_after_three_tries() -> None:
    client, peer = make({})
    with pytest.raises(CommandTimeout) as info:
        await client.command_long(ARM, 1.0)
    assert info.value.tries == 3 and info.value.command == ARM
    assert [m.confirmation for m in peer.sent] == [0, 1, 2]
    assert not isinstance(info.value, CommandRejected)


async def test_denied_is_rejected_with_its_result() -> None:
    client, peer = make({0: [(0.0, 2)]})
    with pytest.raises(CommandRejected) as info:
        await client.command_long(ARM, 1.0)
    assert info.value.result == 2 and "DENIED" in str(info.value)
    assert not isinstance(info.value, CommandUnsupported)
    assert len(peer.sent) == 1


async def test_failed_is_rejected_with_its_result() -> None:
    client, _ = make({0: [(0.0, 4)]})
    with pytest.raises(CommandRejected) as info:
        await client.command_long(ARM, 1.0)
    assert info.value.result == 4


async def test_unsupported_is_its_own_outcome() -> None:
    client, peer = make({0: [(0.0, 3)]})
    with pytest.raises(CommandUnsupported) as info:
        await client.command_long(12345, 1.0)
    assert info.value.result == 3
    assert len(peer.sent) == 1


async def test_in_progress_waits_longer_without_resending() -> None:
    # Final ACK 0.2 s after IN_PROGRESS: four times the per-try timeout, inside the longer wait.
    client, peer = make({0: [(0.0, 5), (0.2, 0)]})
    result = await client.command_long(ARM, 1.0)
    assert result.result == 0
    assert len(peer.sent) == 1
    await finish(peer)


async def test_in_progress_then_silence_is_a_timeout_not_a_resend() -> None:
    client, peer = make({0: [(0.0, 5)]})
    with pytest.raises(CommandTimeout):
        await client.command_long(ARM, 1.0)
    assert len(peer.sent) == 1


async def test_temporarily_rejected_is_retried_later() -> None:
    client, peer = make({0: [(0.0, 1)], 1: [(0.0, 0)]})
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    result = await client.command_long(ARM, 1.0)
    assert result.sends == 2
    assert loop.time() - t0 >= FAST.temporarily_rejected_delay_s * 0.9
    assert [m.confirmation for m in peer.sent] == [0, 0]  # a new attempt, not a lost-ACK resend


async def test_temporarily_rejected_for_ever_is_rejected() -> None:
    client, peer = make({n: [(0.0, 1)] for n in range(10)})
    with pytest.raises(CommandRejected) as info:
        await client.command_long(ARM, 1.0)
    assert info.value.result == 1
    assert len(peer.sent) == FAST.temporarily_rejected_tries


async def test_ack_for_another_system_is_not_ours() -> None:
    client, peer = make({})

    def send(msg: MAVLinkMessage) -> None:
        peer.sent.append(msg)
        client.on_ack(ack(msg.command, 0, target_system=7))

    client._send = send
    with pytest.raises(CommandTimeout):
        await client.command_long(ARM, 1.0)


async def test_two_different_commands_in_flight_are_matched_separately() -> None:
    sent: list[MAVLinkMessage] = []
    client = CommandClient(sent.append, 1, 1, own_system=1, policy=FAST)

    async def answer(when_s: float, command: int, result: int) -> None:
        await asyncio.sleep(when_s)
        client.on_ack(ack(command, result))

    arm, mode, _, _ = await asyncio.gather(
        client.command_long(ARM, 1.0),
        client.command_long(176, 1.0, 4.0),
        answer(0.01, 176, 2),
        answer(0.02, ARM, 0),
        return_exceptions=True,
    )
    assert isinstance(mode, CommandRejected) and mode.command == 176 and mode.result == 2
    assert not isinstance(arm, BaseException) and arm.result == 0 and arm.command == ARM
    assert len(sent) == 2  # each answered on its first send


async def test_cancellation_propagates_and_unregisters_the_matcher() -> None:
    client, _ = make({})
    task = asyncio.get_running_loop().create_task(client.command_long(ARM, 1.0))
    await asyncio.sleep(0.01)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert client._waiting == {}
    # A late ACK after cancellation is counted, not delivered anywhere.
    client.on_ack(ack(ARM, 0))
    assert client.unmatched_acks == 1


async def test_command_int_carries_frame_and_coordinates() -> None:
    client, peer = make({0: [(0.0, 0)]})
    await client.command_int(192, frame=6, param1=-1.0, x=420000000, y=120000000, z=30.0)
    msg = peer.sent[0]
    assert msg.get_type() == "COMMAND_INT"
    assert (msg.frame, msg.x, msg.y, msg.z) == (6, 420000000, 120000000, 30.0)


def test_policy_rejects_nonsense() -> None:
    bad: list[Callable[[], CommandPolicy]] = [
        lambda: CommandPolicy(try_timeout_s=0.0),
        lambda: CommandPolicy(tries=0),
        lambda: CommandPolicy(in_progress_timeout_s=float("nan")),
    ]
    for make_policy in bad:
        with pytest.raises(ValueError):
            make_policy()
