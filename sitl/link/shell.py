"""The vehicle's shell over SERIAL_CONTROL (QGroundControl's MAVLink Console, MAVSDK's ``shell``), as PX4's
``mavlink_shell`` looks to them: a console on SERIAL_CONTROL_DEV_SHELL that echoes what is typed, runs a
line at its newline and answers in SERIAL_CONTROL replies of at most 70 bytes, ending with the ``nsh> ``
prompt.

The commands do what PX4's do, on this vehicle:

* ``help``; ``ver all`` (and ``ver``): the software, its version, Python and the platform;
* ``param show [PATTERN]`` (shell wildcards, ``MPC_*``), ``param set NAME VALUE`` (announced to every
  client as a PARAM_SET is);
* ``commander arm|disarm [-f]|takeoff|land|status|mode NAME`` with PX4's mode names (``posctl``,
  ``altctl``, ``orbit``, ``offboard``, ``auto:mission``, ``auto:loiter``, ``auto:rtl``, ``auto:takeoff``,
  ``auto:land``, ``auto:follow_target``);
* ``listener TOPIC [-n N]``: the next N samples of a flight-log topic (:data:`sitl.logger.topics.TOPICS`),
  printed as the vehicle reaches them in sim time;
* ``status``: mode, arming, landed state, position, battery, sensors' health, sim time.
"""

from __future__ import annotations

import fnmatch
import platform
import shlex
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl import __version__
from sitl.autopilot.parameter_table import ParameterError
from sitl.autopilot.telemetry import snapshot
from sitl.contract.failure_units import unit_names
from sitl.contract.layout import VX, VY, VZ, X, Y, Z
from sitl.contract.modes import Mode
from sitl.contract.parameters import BY_NAME
from sitl.link.udp import UdpLink
from sitl.logger.topics import TOPICS

if TYPE_CHECKING:
    from sitl.link.server import VehicleServer

SHELL_DEVICE = mavlink.SERIAL_CONTROL_DEV_SHELL
CHUNK = 70
PROMPT = "nsh> "
MAX_LINE = 512
MAX_SAMPLES = 50
PX4_MODES = {"posctl": Mode.POSITION, "altctl": Mode.ALTITUDE, "orbit": Mode.ORBIT, "offboard": Mode.OFFBOARD,
             "auto:mission": Mode.MISSION, "auto:loiter": Mode.HOLD, "auto:rtl": Mode.RTL,
             "auto:takeoff": Mode.TAKEOFF, "auto:land": Mode.LAND, "auto:follow_target": Mode.FOLLOW}
"""``commander mode`` names, PX4's."""
TOPIC_BY_NAME = {t.name: t for t in TOPICS}
HELP = """Builtin commands:
  help                     this list
  ver [all]                the software and its version
  param show [PATTERN]     parameters (shell wildcards: MPC_*)
  param set NAME VALUE     set a parameter
  commander arm | disarm [-f] | takeoff | land | status | mode NAME
  listener TOPIC [-n N]    the next N samples of a topic
  status                   the vehicle now
"""


@dataclass
class Listener:
    """A ``listener`` still printing: what, how many more, when the next is due [s of sim time], to whom."""

    topic: object
    left: int
    due_s: float
    link: UdpLink
    addr: tuple[str, int]
    target: tuple[int, int]


class Shell:
    """The shell of one vehicle server."""

    def __init__(self, server: VehicleServer) -> None:
        self.server = server
        self._lines: dict[tuple, bytearray] = {}
        self.listeners: list[Listener] = []

    def handle(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        if msg.device != SHELL_DEVICE:
            return  # PX4 serves its shell only; a serial port is not simulated
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (id(link), addr, target)
        data = bytes(msg.data[:max(0, min(msg.count, CHUNK))])
        if not data:
            self.send(PROMPT, link, addr, target)  # an empty message opens the console: the prompt
            return
        typed = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        line = self._lines.setdefault(key, bytearray())
        out = ""
        for byte in typed:
            if byte == 10:  # the line's end: echo it, run it, prompt again
                text = line.decode("utf-8", "replace")
                line.clear()
                out += text + "\n" + self.run(text.strip(), link, addr, target) + PROMPT
            elif byte in (8, 127):
                del line[-1:]
            elif len(line) < MAX_LINE:
                line.append(byte)
        if out:
            self.send(out, link, addr, target)

    def send(self, text: str, link: UdpLink, addr, target) -> None:
        raw = text.replace("\n", "\r\n").encode()
        for start in range(0, len(raw), CHUNK):
            chunk = raw[start:start + CHUNK]
            link.send(mavlink.MAVLink_serial_control_message(
                SHELL_DEVICE, mavlink.SERIAL_CONTROL_FLAG_REPLY, 0, 0, len(chunk), list(chunk.ljust(CHUNK, b"\0"))),
                addr)  # to the one who typed (pymavlink's SERIAL_CONTROL has no target fields)

    # ------------------------------------------------------------------ commands
    def run(self, text: str, link: UdpLink, addr, target) -> str:
        try:
            words = shlex.split(text)
        except ValueError as exc:
            return f"nsh: {exc}\n"
        if not words:
            return ""
        command, args = words[0], words[1:]
        handler = {"help": lambda a: HELP, "ver": self._ver, "param": self._param, "commander": self._commander,
                   "status": lambda a: self._status(), "listener": lambda a: self._listener(a, link, addr, target)}
        if command not in handler:
            return f"nsh: {command}: command not found\n"
        return handler[command](args)

    @staticmethod
    def _ver(args) -> str:
        lines = ["HW arch: SITL_BICOPTER", f"FW version: bicopter-sitl {__version__}"]
        if args[:1] == ["all"]:
            lines += [f"OS: {platform.system()} {platform.release()}",
                      f"Python: {platform.python_implementation()} {platform.python_version()}"]
        return "\n".join(lines) + "\n"

    def _param(self, args) -> str:
        table = self.server.params.table
        if args[:1] == ["show"] and len(args) <= 2:
            pattern = args[1] if len(args) == 2 else "*"
            names = [p.name for p in table.entries if fnmatch.fnmatchcase(p.name, pattern)]
            rows = [f"  {name}: {_number(table.value(name), BY_NAME[name].integer)}" for name in names]
            return "\n".join(rows + [f"{len(names)}/{len(table)} parameters"]) + "\n"
        if args[:1] == ["set"] and len(args) == 3:
            name, text = args[1], args[2]
            try:
                value = float(text)
            except ValueError:
                return f"param: {text!r} is not a number\n"
            try:
                held = self.server.params.set(name, value)
            except ParameterError as exc:
                return f"param: {exc}\n"
            return f"  {name}: {_number(held, BY_NAME[name].integer)}\n"
        return "usage: param show [PATTERN] | param set NAME VALUE\n"

    def _commander(self, args) -> str:
        ap = self.server.autopilot
        if not args:
            return "usage: commander arm | disarm [-f] | takeoff | land | status | mode NAME\n"
        verb, rest = args[0], args[1:]
        if verb == "arm":
            outcome = ap.arm()
        elif verb == "disarm":
            outcome = ap.disarm(force="-f" in rest, reason="by the shell")
        elif verb == "takeoff":
            outcome = ap.takeoff(None)
        elif verb == "land":
            outcome = ap.land()
        elif verb == "status":
            return self._status()
        elif verb == "mode" and len(rest) == 1 and rest[0] in PX4_MODES:
            outcome = ap.set_mode(PX4_MODES[rest[0]])
        elif verb == "mode":
            return f"commander: mode one of {', '.join(PX4_MODES)}\n"
        else:
            return f"commander: unknown command {verb!r}\n"
        return (outcome.message or ("done" if outcome.accepted else "refused")) + "\n"

    def _status(self) -> str:
        t = snapshot(self.server.autopilot)
        e, b = t.estimate, t.battery
        unhealthy = unit_names(t.unhealthy_units)
        lines = [f"sim time: {t.t_s:.3f} s",
                 f"mode: {Mode.from_custom_mode(t.custom_mode).name}, {'armed' if t.armed else 'disarmed'}"
                 f"{', flight terminated' if t.terminated else ''}",
                 f"landed state: {t.landed_state}",
                 f"position NED: {e[X]:.2f} {e[Y]:.2f} {e[Z]:.2f} m, velocity {e[VX]:.2f} {e[VY]:.2f} {e[VZ]:.2f} m/s",
                 f"battery: {b.voltage_v:.2f} V, {b.current_a:.1f} A, {100 * b.remaining:.0f} %",
                 f"sensors: {'all healthy' if not unhealthy else 'unhealthy ' + ', '.join(unhealthy)}"]
        return "\n".join(lines) + "\n"

    def _listener(self, args, link, addr, target) -> str:
        if not args or args[0] not in TOPIC_BY_NAME:
            return f"listener: a topic of {', '.join(TOPIC_BY_NAME)}\n"
        count = 1
        if len(args) == 3 and args[1] == "-n" and args[2].isdigit():
            count = min(max(int(args[2]), 1), MAX_SAMPLES)
        elif len(args) != 1:
            return "usage: listener TOPIC [-n N]\n"
        topic = TOPIC_BY_NAME[args[0]]
        text = self._sample(topic)
        if count > 1:
            self.listeners.append(Listener(topic, count - 1, self.server.autopilot.t_s + 1.0 / topic.rate_hz,
                                           link, addr, target))
        return text

    def _sample(self, topic) -> str:
        t = snapshot(self.server.autopilot)
        values = topic.sample(t, self.server.home)
        lines = [f"TOPIC: {topic.name}", f"    timestamp: {t.t_us}"]
        for (_, name, count), value in zip(topic.fields, values, strict=True):
            shown = "[" + ", ".join(_short(v) for v in value) + "]" if count else _short(value)
            lines.append(f"    {name}: {shown}")
        return "\n".join(lines) + "\n"

    def service(self) -> None:
        """Print the listeners' samples that are due (called after every step)."""
        now = self.server.autopilot.t_s
        for listener in list(self.listeners):
            if now + 1e-9 < listener.due_s:
                continue
            text = self._sample(listener.topic)
            listener.left -= 1
            listener.due_s = now + 1.0 / listener.topic.rate_hz
            if listener.left <= 0:
                self.listeners.remove(listener)
                text += PROMPT
            self.send(text, listener.link, listener.addr, listener.target)


def _number(value: float, integer: bool) -> str:
    return f"{int(value)}" if integer else f"{value:.4f}"


def _short(value) -> str:
    return f"{value:.5f}" if isinstance(value, float) else str(int(value))
