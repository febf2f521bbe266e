"""A schematic side view of the set-up drawn from telemetry: launch arm, catapult, ball flight
and the 2-DOF striking arm (paper Figs 1-2). Used live and when replaying recorded samples."""

from __future__ import annotations

import math

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QBrush, QColor, QPainter, QPainterPath, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from robota_gui.robot import RobotState

# Scene in metres: catapult at x = 0, the racket plane at x = 1 (as the simulator reports the
# ball), ground at y = 0.
_X_MIN, _X_MAX, _Y_MIN, _Y_MAX = -0.35, 1.35, -0.05, 0.75
_CAPTION_PX = 24  # the caption's first line, above the drawing
_SHOULDER = (1.12, 0.5)
_LINK1_M, _LINK2_M = 0.13, 0.11


def _round_pen(colour: QColor, width: float) -> QPen:
    pen = QPen(colour, width)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    return pen


class RobotView(QWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._state: RobotState | None = None
        self._aim: tuple[float, float] | None = None
        self._target: tuple[float, float] | None = None
        self._trail: list[tuple[float, float]] = []
        self.caption_lines: list[str] = []  # as last painted
        self.setMinimumSize(320, 200)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    @property
    def state(self) -> RobotState | None:
        return self._state

    def set_state(self, state: RobotState | None) -> None:
        if state is self._state:
            return
        if state is not None and state.ball_x_m is not None and state.ball_y_m is not None:
            self._trail.append((state.ball_x_m, state.ball_y_m))
            del self._trail[:-40]
        elif state is not None and not state.trial_active:
            self._trail.clear()
        self._state = state
        self.update()

    @property
    def aim(self) -> tuple[float, float] | None:
        return self._aim

    def set_aim(self, aim_deg: tuple[float, float] | None) -> None:
        """Where the stick points (θ1, θ2 in degrees): a dashed ghost arm; None hides it."""
        if aim_deg is not None:
            aim_deg = (round(aim_deg[0], 1), round(aim_deg[1], 1))
        if aim_deg != self._aim:
            self._aim = aim_deg
            self.update()

    @property
    def target(self) -> tuple[float, float] | None:
        return self._target

    def set_target(self, pose_deg: tuple[float, float] | None) -> None:
        """A pose to aim for (the hint: where the simulated robot hits, or the last hit's
        pose): a faint green arm with a ring at the racket; None hides it."""
        if pose_deg is not None:
            pose_deg = (round(pose_deg[0], 1), round(pose_deg[1], 1))
        if pose_deg != self._target:
            self._target = pose_deg
            self.update()

    def _arm_points(
        self, theta1_deg: float, theta2_deg: float
    ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        t1 = math.radians(theta1_deg + 105.0)
        t2 = math.radians(theta2_deg)
        sh = _SHOULDER
        el = (sh[0] - _LINK1_M * math.sin(t1), sh[1] - _LINK1_M * math.cos(t1))
        hand = (el[0] - _LINK2_M * math.sin(t1 + t2), el[1] - _LINK2_M * math.cos(t1 + t2))
        return sh, el, hand

    def _ghost_arm(
        self, p: QPainter, pose_deg: tuple[float, float], colour: QColor, style: Qt.PenStyle
    ) -> QPointF:
        """The striking arm at `pose_deg`, drawn as a thin line; returns the hand's point."""
        sh, el, hand = self._arm_points(*pose_deg)
        pen = QPen(colour, 3, style)
        pen.setCapStyle(Qt.PenCapStyle.RoundCap)
        p.setPen(pen)
        p.setBrush(Qt.BrushStyle.NoBrush)
        path = QPainterPath(self._to_px(*sh))
        path.lineTo(self._to_px(*el))
        path.lineTo(self._to_px(*hand))
        p.drawPath(path)
        return self._to_px(*hand)

    def _to_px(self, x: float, y: float) -> QPointF:
        # The drawing keeps clear of the caption's first line: on a wide, low view it filled
        # the whole height and the caption sat on Robota's head.
        w, h = self.width(), self.height() - _CAPTION_PX
        sx = w / (_X_MAX - _X_MIN)
        sy = h / (_Y_MAX - _Y_MIN)
        s = min(sx, sy)
        ox = (w - s * (_X_MAX - _X_MIN)) / 2
        oy = (h - s * (_Y_MAX - _Y_MIN)) / 2
        return QPointF(ox + (x - _X_MIN) * s, _CAPTION_PX + h - oy - (y - _Y_MIN) * s)

    def paintEvent(self, event) -> None:  # Qt override
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor("#f7f7f2"))
        st = self._state
        ink = QColor("#333333")
        # Ground and table.
        p.setPen(QPen(ink, 2))
        p.drawLine(self._to_px(_X_MIN, 0.0), self._to_px(_X_MAX, 0.0))
        p.fillRect(QRectF(self._to_px(-0.3, 0.2), self._to_px(1.3, 0.18)), QColor("#2e7d32"))
        # Robota's body, behind the table.
        p.setBrush(QBrush(QColor("#d9d9e6")))
        p.drawRoundedRect(QRectF(self._to_px(0.35, 0.62), self._to_px(0.65, 0.3)), 8, 8)
        p.drawEllipse(QRectF(self._to_px(0.43, 0.74), self._to_px(0.57, 0.62)))
        # Catapult and the right (launch) arm.
        launching = st is not None and st.launch_arm == "launching"
        p.setBrush(QBrush(QColor("#8d6e63")))
        p.drawRect(QRectF(self._to_px(-0.08, 0.26), self._to_px(0.08, 0.2)))
        arm_angle = math.radians(-60 if launching else 20)
        a0 = (0.35, 0.5)
        a1 = (a0[0] - 0.25 * math.cos(arm_angle), a0[1] + 0.25 * math.sin(arm_angle))
        p.setPen(_round_pen(QColor("#c62828") if launching else ink, 6))
        p.drawLine(self._to_px(*a0), self._to_px(*a1))
        # Striking arm: at theta1 = -105 deg the upper arm hangs down; raising theta1 swings it
        # towards the ball's path, reaching it at the hitting pose (theta1 ~ 0, theta2 ~ 21).
        if self._target is not None:
            hand = self._ghost_arm(p, self._target, QColor(51, 105, 30, 150), Qt.PenStyle.DotLine)
            p.drawEllipse(hand, 9.0, 9.0)
        if self._aim is not None:
            self._ghost_arm(p, self._aim, QColor("#7e57c2"), Qt.PenStyle.DashLine)
        sh, el, hand = self._arm_points(
            st.theta1_deg if st else -105.0, st.theta2_deg if st else 0.0
        )
        striking = st is not None and st.strike_arm == "striking"
        p.setPen(_round_pen(QColor("#1565c0") if striking else ink, 6))
        p.setBrush(Qt.BrushStyle.NoBrush)
        path = QPainterPath(self._to_px(*sh))
        path.lineTo(self._to_px(*el))
        path.lineTo(self._to_px(*hand))
        p.drawPath(path)
        p.setPen(QPen(ink, 1))
        p.setBrush(QBrush(QColor("#e53935")))
        r = self._to_px(hand[0] + 0.035, hand[1] + 0.035)
        q = self._to_px(hand[0] - 0.035, hand[1] - 0.035)
        p.drawEllipse(QRectF(q, r).normalized())
        # Ball and its recent path.
        p.setPen(QPen(QColor("#ff9800"), 1, Qt.PenStyle.DotLine))
        for (x0, y0), (x1, y1) in zip(self._trail, self._trail[1:], strict=False):
            p.drawLine(self._to_px(x0, 0.26 + y0), self._to_px(x1, 0.26 + y1))
        if st is not None and st.ball_x_m is not None and st.ball_y_m is not None:
            p.setPen(QPen(ink, 1))
            p.setBrush(QBrush(QColor("#ff9800")))
            c = self._to_px(st.ball_x_m, 0.26 + st.ball_y_m)
            p.drawEllipse(c, 6, 6)
        # Caption.
        p.setPen(ink)
        if st is None:
            parts = ["no telemetry"]
        else:
            parts = [
                f"θ1 {st.theta1_deg:6.1f}°  θ2 {st.theta2_deg:6.1f}°",
                f"launch arm: {st.launch_arm}",
                f"strike arm: {st.strike_arm}",
                *(["E-STOP"] if st.is_estopped else []),
            ]
        self.caption_lines = _fill_lines(parts, p.fontMetrics(), self.width() - 12)
        text = "\n".join(self.caption_lines)
        # On a narrow window the caption reaches the drawing: a pale band keeps it readable.
        caption = QRectF(6, 4, self.width() - 12, 18 * len(self.caption_lines))
        band = p.boundingRect(caption, Qt.AlignmentFlag.AlignLeft, text).adjusted(-3, 0, 3, 0)
        p.fillRect(band, QColor(247, 247, 242, 220))
        p.drawText(caption, Qt.AlignmentFlag.AlignLeft, text)
        p.end()


def _fill_lines(parts: list[str], metrics, width: float, gap: str = "   ") -> list[str]:
    """The caption's parts on as few lines as fit ``width``, never splitting a part: on a
    narrow view the strike arm's state and an E-STOP go onto a line of their own rather than
    past the edge."""
    lines: list[str] = []
    for part in parts:
        if lines and metrics.horizontalAdvance(lines[-1] + gap + part) <= width:
            lines[-1] += gap + part
        else:
            lines.append(part)
    return lines
