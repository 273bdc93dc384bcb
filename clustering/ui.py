"""UI (thesis 5.2, 4.2): the LCD and the four keys.

Key map (EyeBot keys 1-4, pressed with `swarm-ctl key`):
  KEY1  start the clustering          KEY2  next LCD page (status / sensors)
  KEY3  no function (ignored)         KEY4  stop the clustering (motors stop)
"""

from __future__ import annotations

from clustering.behavior import Status
from clustering.starter import Starter
from robotics.runtime import Devices

REFRESH_S = 0.5
KEY_START, KEY_PAGE, KEY_STOP = 1, 2, 4


class UI:
    def __init__(self, devices: Devices, status: Status, starter: Starter) -> None:
        self.devices, self.status, self.starter = devices, status, starter
        self.page = 0

    def lines(self) -> list[str]:
        s = self.status
        head = [f"Robot {s.robot_id} [{s.strategy}]", f"state: {s.state}"]
        if self.page == 0:
            body = [
                f"beh: {s.behavior}",
                f"pushed: {s.cubes_pushed}",
                f"density: {s.density:.3f}",
                s.note,
            ]
        else:
            d = self.devices.drive.last
            pose = f"pose {d.x:+.2f} {d.y:+.2f} {d.theta_deg:+.0f}" if d else "pose -"
            stats = self.devices.radio.stats
            body = [
                pose,
                f"radio tx {stats['sent']} rx {stats['received']}",
                f"t={self.devices.timer.now():.1f}s",
                "",
            ]
        return [*head, *body, "1:start 2:page 4:stop"]

    async def run(self) -> None:
        """Task: react to keys and refresh the LCD every REFRESH_S simulated seconds."""
        lcd, keyboard, timer = self.devices.lcd, self.devices.keyboard, self.devices.timer
        while True:
            lcd.show(self.lines())
            try:
                key = await timer.wait_for(keyboard.wait_key(), REFRESH_S)
            except TimeoutError:
                continue
            if key == KEY_START:
                self.starter.start()
                self.status.state = "running"
            elif key == KEY_STOP:
                self.starter.stop()
                self.status.state = "stopping"
            elif key == KEY_PAGE:
                self.page = 1 - self.page
            lcd.show(self.lines())
            lcd.flush(force=True)
