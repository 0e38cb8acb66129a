"""The rig's specification numbers, written once (one job: say what the rig is).

Every module that needs one of these numbers reads it from here: the simulated rig
(:mod:`labkit.rig.sim`), the serial driver (:mod:`labkit.rig.serial`), the wire protocol
(:mod:`labkit.rig.protocol`), the firmware emulator (:mod:`labkit.rig.emulator`) and the
option tables (:mod:`labkit.rig.options`). Plain numbers only: importing this module loads
nothing else (the serial driver must run without the simulation code).

Sources (docs/sources.md, "Plausible rig numbers"): the Quanser QUBE-Servo 2 catalogue for the
loop rate, the amplifier's recommended input range, the encoder resolution and the velocity
filter; labkit/rig/PROTOCOL.md (section 7) for the defaults a device restores on every HELLO;
labkit's own choices are marked as such, with the reason.
"""

from __future__ import annotations

__all__ = [
    "LOOP_RATE",
    "EMULATOR_RATE",
    "AMPLIFIER_LIMIT",
    "SERIAL_VOLTAGE_CLAMP",
    "COUNTS_PER_REV",
    "ENCODER_NOISE",
    "VELOCITY_CUTOFF",
    "LOOP_DELAY",
    "WATCHDOG_TIMEOUT",
    "WATCHDOG_RANGE",
    "KEEPALIVE_INTERVAL",
    "DEFAULT_LIMITS",
    "RELEASE_TILTS",
    "HOST_STALL_LIMIT",
]

#: Control loop and sample rate of the rig's computer, Hz (QUBE-Servo 2: 500 Hz default loop;
#: docs/sources.md). The simulated rig's default ``rate``.
LOOP_RATE = 500.0

#: Loop rate of the firmware emulator by default, Hz (labkit's choice: 1 kHz exercises the
#: serial link at twice the design rate; ``--rate 500`` gives the design rate).
EMULATOR_RATE = 1000

#: The amplifier's saturation, V (QUBE-Servo 2: +-10 V recommended input, 15 V maximum;
#: docs/sources.md). The simulated rig's ``u_max`` and the emulator's ``max_voltage``.
AMPLIFIER_LIMIT = 10.0

#: Voltage clamp a real rig applies after power-up and after every HELLO, V (PROTOCOL.md
#: section 7; labkit's choice: half the recommended input, so that a first closed loop on new
#: hardware cannot drive the arm at full speed). A lab may raise it up to the rig's
#: ``max_voltage`` in its lab configuration file (:mod:`labkit.rig.limits`).
SERIAL_VOLTAGE_CLAMP = 5.0

#: Encoder counts per revolution, both encoders (QUBE-Servo 2: 2048 counts/rev in quadrature;
#: docs/sources.md). A real rig reports its own in HELLO_REPLY.
COUNTS_PER_REV = 2048

#: Encoder jitter before quantization, standard deviation in counts (labkit's choice for the
#: simulated rig: a quarter count makes the last bit flicker as on a real bench).
ENCODER_NOISE = 0.25

#: Cut-off ``wc`` of the filtered-derivative velocity estimate ``wc s / (s + wc)``, rad/s
#: (QUBE-Servo 2 examples: 50 s/(s + 50); docs/sources.md). It is also the bandwidth the loop
#: can follow (handout section 2.3).
VELOCITY_CUTOFF = 50.0

#: Loop delay of the rig's computer, samples: the output computed from one reading is applied
#: at the next tick (a computer that reads, computes and writes within one period).
LOOP_DELAY = 1

#: Watchdog timeout a device applies after every HELLO, s (PROTOCOL.md section 7: 200 ms,
#: four keepalive intervals).
WATCHDOG_TIMEOUT = 0.2

#: Watchdog timeouts every device must accept, s, inclusive (PROTOCOL.md section 7).
WATCHDOG_RANGE = (0.01, 1.0)

#: Interval between the host's keepalive PINGs, s (PROTOCOL.md section 7: a quarter of the
#: default watchdog timeout, so three lost pings in a row are survived).
KEEPALIVE_INTERVAL = 0.05

#: The firmware's safe default trip limits, restored on every HELLO (PROTOCOL.md section 7):
#: arm angle (rad), arm speed and pendulum speed (rad/s). The pendulum falling from upright
#: reaches about 21 rad/s on the nominal rig, the arm at the 5 V clamp about 17 rad/s when it
#: reaches the angle limit: normal experiments stay well inside.
DEFAULT_LIMITS: dict[str, float] = {
    "arm_angle_limit": 2.5,
    "arm_speed_limit": 30.0,
    "pendulum_speed_limit": 40.0,
}

#: The tilts from which a student releases the pendulum near upright when the controller
#: takes over, rad (issue 10: 0.05-0.1 rad, about 3-6 degrees); a design approval
#: (:mod:`labkit.rig.approval`) evaluates the gains from these.
RELEASE_TILTS = (0.05, 0.1)

#: How long the serial host's keepalive feeder process goes on feeding the rig's watchdog
#: after the host's interpreter last ran, s (labkit's choice; labkit.rig.serial.FEEDER_CODE).
#: It covers a cell that holds the GIL or a busy machine (0.2-0.7 s stalls were seen) and
#: ends at a hung kernel: the watchdog then fires this much plus its timeout after the stall
#: began, while the firmware's own PD law, clamp and trips keep acting. A host process that
#: dies stops the feeder at once (the watchdog fires within its timeout, as without it).
HOST_STALL_LIMIT = 1.0
