"""A robot on the Zenoh driver contract of the service, simulated: a template for a real robot's bridge.

It publishes its joint state on STATE_KEY (JSON {"name": [...], "position": [...]}) at --rate Hz and
follows the setpoints it receives on COMMAND_KEY (JSON {"name", "velocity", "position", "time"}):
in velocity mode it integrates the last velocities over the time between its own state updates, in
position mode it takes the positions.

    python examples/service/fake_robot.py --joints q1=0.3 q2=0.6 &
    etasl upload arm task.json --driver-state-key lab/arm/joint_states --driver-command-key lab/arm/command
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from typing import Any

from etasl.network.session import NetworkConfig, open_session


class FakeRobot:
    """Joint positions that follow the setpoints; ``publishing`` pauses the joint states (a lost robot)."""

    def __init__(self, joints: dict[str, float], mode: str = "velocity"):
        self.q = dict(joints)
        self.velocity = {n: 0.0 for n in joints}
        self.mode = mode
        self.commands = 0
        self.publishing = True
        self._lock = threading.Lock()
        self._stop = threading.Event()

    def on_command(self, sample: Any) -> None:
        data = json.loads(sample.payload.to_bytes())
        with self._lock:
            self.commands += 1
            if self.mode == "position":
                self.q.update({n: p for n, p in zip(data["name"], data["position"]) if n in self.q})
            else:
                self.velocity.update({n: v for n, v in zip(data["name"], data["velocity"]) if n in self.q})

    def step(self, dt: float) -> bytes:
        with self._lock:
            if self.mode == "velocity":
                for n in self.q:
                    self.q[n] += self.velocity[n] * dt
            names = list(self.q)
            return json.dumps({"name": names, "position": [self.q[n] for n in names]}).encode()

    def run(self, session: Any, state_key: str, command_key: str, rate: float) -> None:
        """Publishes and follows until :meth:`stop`."""
        subscriber = session.declare_subscriber(command_key, self.on_command)
        publisher = session.declare_publisher(state_key)
        period, last = 1.0 / rate, time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            state = self.step(now - last)
            last = now
            if self.publishing:
                publisher.put(state)
        subscriber.undeclare()
        publisher.undeclare()

    def stop(self) -> None:
        self._stop.set()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--joints", nargs="+", default=["q1=0.3", "q2=0.6"], metavar="NAME=POSITION")
    parser.add_argument("--state-key", default="lab/arm/joint_states")
    parser.add_argument("--command-key", default="lab/arm/command")
    parser.add_argument("--mode", choices=("velocity", "position"), default="velocity")
    parser.add_argument("--rate", type=float, default=500.0)
    args = parser.parse_args()
    joints = {name: float(value) for name, _, value in (j.partition("=") for j in args.joints)}
    session = open_session(NetworkConfig(listen=(), connect=(args.connect,)), serving=False)
    robot = FakeRobot(joints, args.mode)
    try:
        robot.run(session, args.state_key, args.command_key, args.rate)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()


if __name__ == "__main__":
    main()
