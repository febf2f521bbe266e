// Skeleton of an Arduino board for the Robota reference firmware (ATmega2560, e.g. Mega 2560).
// It implements board.h on the Arduino core; a lab fills in its drives where it says WIRE.
// Build in the Arduino IDE with protocol.c, protocol.h and board.h in the same sketch folder,
// and -DROBOTA_MEMORY_POOL=2048 -DROBOTA_TX_BUF=512 (docs/firmware.md, "RAM").
//
// Pin map: change it here and nowhere else.
//
// | signal                 | pin | direction | what to wire                                      |
// | ---------------------- | --- | --------- | ------------------------------------------------- |
// | UART to the host       | 0/1 | -         | USB (Serial); 115200 8N1, no flow control         |
// | catapult drive PWM     | 5   | out       | motor driver PWM of the right (launching) arm     |
// | catapult drive enable  | 6   | out       | driver enable; low = coast (e-stop)               |
// | strike joint 1 servo   | 9   | out       | left arm joint 1 servo signal                     |
// | strike joint 2 servo   | 10  | out       | left arm joint 2 servo signal                     |
// | joint 1 readback       | A0  | in        | servo feedback potentiometer, joint 1             |
// | joint 2 readback       | A1  | in        | servo feedback potentiometer, joint 2             |
// | racket hit sensor      | 2   | in (INT0) | piezo/contact on the racket, via a comparator     |
// | ball-gone sensor       | 3   | in        | optional light gate behind the racket; else timed |
// | e-stop button          | 18  | in        | normally-closed mushroom button to GND, pull-up   |
//
// The e-stop button must ALSO cut the motor power in hardware: the firmware latch is the
// protocol's part (section 8), not the only safety.

#include <Arduino.h>
#include <Servo.h>

extern "C" {
#include "board.h"
#include "protocol.h"
}

namespace {

const uint8_t PIN_CATAPULT_PWM = 5;
const uint8_t PIN_CATAPULT_ENABLE = 6;
const uint8_t PIN_JOINT1_SERVO = 9;
const uint8_t PIN_JOINT2_SERVO = 10;
const uint8_t PIN_JOINT1_FEEDBACK = A0;
const uint8_t PIN_JOINT2_FEEDBACK = A1;
const uint8_t PIN_HIT_SENSOR = 2;
const uint8_t PIN_BALL_GONE = 3;
const uint8_t PIN_ESTOP = 18;

// Servo calibration (WIRE): microseconds at -105 deg and at +21.27 deg, ADC counts likewise.
const int32_t SERVO_US_MIN = 600, SERVO_US_MAX = 2400;
const int32_t ADC_MIN = 80, ADC_MAX = 940;
// Without a light gate, a ball is gone this long after the launch (docs/protocol.md sec. 6).
const uint32_t BALL_GONE_AFTER_MS = 1800;
const uint32_t CATAPULT_SWING_MS = 60;

Servo joint1, joint2;
volatile bool is_hit = false;
volatile uint32_t hit_ms = 0;
uint32_t launch_ms = 0, catapult_off_ms = 0;
bool is_catapult_on = false;
// A move: interpolated here at every loop, so the servos follow the protocol's constant speed.
int32_t from1, from2, to1, to2;
uint32_t move_start_ms, move_end_ms;

void on_hit() {
  if (!is_hit) {
    hit_ms = millis();  // stamped in the interrupt: the contact time, not the poll time
    is_hit = true;
  }
}

int32_t servo_us(int32_t mdeg) {
  return SERVO_US_MIN + (mdeg - ROBOTA_THETA_MIN_MDEG) * (SERVO_US_MAX - SERVO_US_MIN) /
                            (ROBOTA_THETA_MAX_MDEG - ROBOTA_THETA_MIN_MDEG);
}

void pose_at(uint32_t t, int32_t *a, int32_t *b) {
  if (t >= move_end_ms || move_end_ms <= move_start_ms) {
    *a = to1;
    *b = to2;
  } else if (t <= move_start_ms) {
    *a = from1;
    *b = from2;
  } else {
    int32_t f = (int32_t)((t - move_start_ms) * 1000UL / (move_end_ms - move_start_ms));
    *a = from1 + (to1 - from1) / 1000 * f;
    *b = from2 + (to2 - from2) / 1000 * f;
  }
}

}  // namespace

extern "C" {

uint32_t board_clock_ms(void) { return millis(); }
uint16_t board_entropy(void) { return (uint16_t)(analogRead(A15) * 31 + micros()); }  // A15 floating
const char *board_serial(void) { return "MEGA-0001"; }  // WIRE: your robot's serial number
unsigned board_caps(void) { return BOARD_CAP_HIT_SENSOR | BOARD_CAP_TRIAL | BOARD_CAP_TELEMETRY; }

void board_catapult_drive(uint16_t v_milli) {
  is_hit = false;
  launch_ms = millis();
  digitalWrite(PIN_CATAPULT_ENABLE, HIGH);
  analogWrite(PIN_CATAPULT_PWM, (int)((uint32_t)v_milli * 255U / 1000U));
  is_catapult_on = true;
  catapult_off_ms = launch_ms + CATAPULT_SWING_MS;
}

void board_catapult_abort(void) {
  analogWrite(PIN_CATAPULT_PWM, 0);
  digitalWrite(PIN_CATAPULT_ENABLE, LOW);
  is_catapult_on = false;
}

void board_catapult_maintain(void) {}

void board_arm_move(int32_t t1, int32_t t2, uint16_t speed_dps, uint32_t start_ms) {
  uint32_t now = millis();
  int32_t d1, d2, far;
  // The loop is never late by more than a tick here, so the pose now is the start pose.
  pose_at(now, &from1, &from2);
  to1 = t1;
  to2 = t2;
  d1 = labs(to1 - from1);
  d2 = labs(to2 - from2);
  far = d1 > d2 ? d1 : d2;
  move_start_ms = start_ms;
  move_end_ms = move_start_ms + (uint32_t)(far / speed_dps);
}

void board_arm_hold(void) {
  uint32_t now = millis();
  pose_at(now, &from1, &from2);
  to1 = from1;
  to2 = from2;
  move_start_ms = move_end_ms = now;
}

void board_arm_read(int32_t *t1, int32_t *t2) {
  // The feedback potentiometers, so a stalled joint reports where it really is.
  *t1 = ROBOTA_THETA_MIN_MDEG + (analogRead(PIN_JOINT1_FEEDBACK) - ADC_MIN) *
                                    (ROBOTA_THETA_MAX_MDEG - ROBOTA_THETA_MIN_MDEG) / (ADC_MAX - ADC_MIN);
  *t2 = ROBOTA_THETA_MIN_MDEG + (analogRead(PIN_JOINT2_FEEDBACK) - ADC_MIN) *
                                    (ROBOTA_THETA_MAX_MDEG - ROBOTA_THETA_MIN_MDEG) / (ADC_MAX - ADC_MIN);
}

bool board_arm_is_moving(void) { return (int32_t)(millis() - move_end_ms) < 0; }

bool board_hit_sensor(uint32_t *t_ms) {
  if (!is_hit) return false;
  noInterrupts();
  *t_ms = hit_ms;
  interrupts();
  return true;
}

bool board_ball_is_gone(void) {
  return digitalRead(PIN_BALL_GONE) == LOW || millis() - launch_ms >= BALL_GONE_AFTER_MS;
}

bool board_ball_position(int32_t *, int32_t *) { return false; }  // no ball tracker

bool board_estop_pressed(void) { return digitalRead(PIN_ESTOP) == HIGH; }  // NC to GND: open = pressed

}  // extern "C"

static robota r;

void setup() {
  Serial.begin(115200);
  pinMode(PIN_CATAPULT_ENABLE, OUTPUT);
  pinMode(PIN_HIT_SENSOR, INPUT);
  pinMode(PIN_BALL_GONE, INPUT_PULLUP);
  pinMode(PIN_ESTOP, INPUT_PULLUP);
  attachInterrupt(digitalPinToInterrupt(PIN_HIT_SENSOR), on_hit, RISING);
  joint1.attach(PIN_JOINT1_SERVO);
  joint2.attach(PIN_JOINT2_SERVO);
  robota_init(&r);
}

// Never blocks: read what arrived, run the timers, write what the UART can take now.
void loop() {
  uint8_t buf[32];
  size_t n = 0;
  while (n < sizeof buf && Serial.available() > 0) buf[n++] = (uint8_t)Serial.read();
  if (n) robota_feed(&r, buf, n);
  robota_tick(&r);
  if (is_catapult_on && (int32_t)(millis() - catapult_off_ms) >= 0) {
    analogWrite(PIN_CATAPULT_PWM, 0);  // the swing is over; the arm springs back
    is_catapult_on = false;
  }
  int32_t a, b;
  pose_at(millis(), &a, &b);
  joint1.writeMicroseconds((int)servo_us(a));
  joint2.writeMicroseconds((int)servo_us(b));
  const uint8_t *out;
  size_t room = (size_t)Serial.availableForWrite();
  size_t k = robota_tx_peek(&r, &out, room);
  if (k) robota_tx_consume(&r, Serial.write(out, k));
}
