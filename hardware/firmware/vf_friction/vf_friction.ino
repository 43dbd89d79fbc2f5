// vf_friction: the VF hand's two friction-surface servos (HiTec HS-85MG) on an Arduino.
//
// Speaks hardware/firmware/PROTOCOL.md, version 1, and nothing else: one line per command
// (HELLO, QUERY, SET left=<high|low> right=<high|low>), each with a sequence number and an
// XOR checksum, one reply per line. vfopt.hardware.emulator.friction mirrors handleLine()
// check for check; tests/hardware/test_friction.py replays PROTOCOL.md's examples against
// the emulator and, where a C++ compiler is installed, against this file.
//
// Safety: both surfaces are HIGH at power-up (written before the servos are attached, so
// the first pulse already holds them high), and go HIGH again when a surface is low and no
// command has been acknowledged for WATCHDOG_MS. A SET of both low, or one that changes the
// held finger without going through high/high, is refused.
//
// Upload with the Arduino IDE or arduino-cli (board: Arduino Uno or Nano), see
// hardware/README.md. The servos give no feedback: the host times the switch.

#include <Servo.h>
#include <stdio.h>
#include <string.h>

// ---- configuration: check these against your hand -----------------------------------
const uint8_t LEFT_PIN = 9;          // the left finger's servo (the finger at the frame's origin)
const uint8_t RIGHT_PIN = 10;        // the right finger's servo
const uint8_t LEFT_HIGH_DEG = 30;    // servo angle that exposes the high-friction rubber on the left finger
const uint8_t LEFT_LOW_DEG = 120;    // servo angle that covers it with the low-friction insert
const uint8_t RIGHT_HIGH_DEG = 150;  // the right servo is mounted mirrored
const uint8_t RIGHT_LOW_DEG = 60;
const unsigned long BAUD = 115200;
const unsigned long WATCHDOG_MS = 1000;  // 0: off
// ---------------------------------------------------------------------------------------

const char NAME[] = "vf_friction";
const uint8_t VERSION = 1;
const uint8_t MAX_LINE = 63;         // bytes before the LF, checksum included
const uint8_t MAX_TOKENS = 4;
const unsigned long MAX_SEQ = 65535;

Servo leftServo;
Servo rightServo;
bool leftHigh = true;
bool rightHigh = true;
char line[MAX_LINE + 1];
uint8_t lineLength = 0;
bool overflow = false;
bool acknowledged = false;           // a command has been acknowledged since power-up
unsigned long lastAckMs = 0;

const char *level(bool high) { return high ? "high" : "low"; }

void command(bool left, bool right) {
  leftHigh = left;
  rightHigh = right;
  leftServo.write(left ? LEFT_HIGH_DEG : LEFT_LOW_DEG);
  rightServo.write(right ? RIGHT_HIGH_DEG : RIGHT_LOW_DEG);
}

uint8_t checksum(const char *body, size_t length) {
  uint8_t sum = 0;
  for (size_t i = 0; i < length; ++i) sum ^= (uint8_t)body[i];
  return sum;
}

// "<kind> <seq> <what> left=<level> right=<level>*CC\n"
void reply(const char *kind, const char *seq, const char *what) {
  static const char HEX_DIGITS[] = "0123456789ABCDEF";
  char out[96];
  int n = snprintf(out, sizeof out, "%s %s %s left=%s right=%s", kind, seq, what, level(leftHigh), level(rightHigh));
  if (n < 0 || n >= (int)sizeof out - 4) return;
  uint8_t sum = checksum(out, (size_t)n);
  out[n++] = '*';
  out[n++] = HEX_DIGITS[sum >> 4];
  out[n++] = HEX_DIGITS[sum & 0x0F];
  out[n++] = '\n';
  Serial.write((const uint8_t *)out, (size_t)n);
}

void ack(const char *seq, const char *what) {
  acknowledged = true;
  lastAckMs = millis();
  reply("ACK", seq, what);
}

bool isHexUpper(char c) { return (c >= '0' && c <= '9') || (c >= 'A' && c <= 'F'); }
uint8_t hexValue(char c) { return c <= '9' ? c - '0' : c - 'A' + 10; }

// 1 to 5 digits, at most 65535; writes the number without leading zeros into out.
bool parseSeq(const char *token, char *out, size_t size) {
  size_t length = strlen(token);
  if (length < 1 || length > 5) return false;
  unsigned long value = 0;
  for (size_t i = 0; i < length; ++i) {
    if (token[i] < '0' || token[i] > '9') return false;
    value = value * 10 + (unsigned long)(token[i] - '0');
  }
  if (value > MAX_SEQ) return false;
  snprintf(out, size, "%lu", value);
  return true;
}

// One complete line (without its LF): checksum, tokens, sequence number, command,
// arguments, safety rules, in that order; the first failure is the reply.
void handleLine(char *text, uint8_t length, bool tooLong) {
  if (tooLong) { reply("NAK", "-", "too_long"); return; }
  if (length == 0) return;  // an empty line gets no reply
  if (memchr(text, '\0', length) != NULL) { reply("NAK", "-", "checksum"); return; }  // a NUL is line noise
  text[length] = '\0';
  char *star = strrchr(text, '*');
  if (star == NULL || (text + length) - star != 3 || !isHexUpper(star[1]) || !isHexUpper(star[2]) ||
      checksum(text, (size_t)(star - text)) != (uint8_t)(hexValue(star[1]) << 4 | hexValue(star[2]))) {
    reply("NAK", "-", "checksum");
    return;
  }
  *star = '\0';
  char *tokens[MAX_TOKENS + 1];
  uint8_t count = 0;
  tokens[count++] = text;
  for (char *p = text; *p; ++p) {
    if (*p != ' ') continue;
    *p = '\0';
    if (count > MAX_TOKENS) { reply("NAK", "-", "syntax"); return; }
    tokens[count++] = p + 1;
  }
  if (count > MAX_TOKENS) { reply("NAK", "-", "syntax"); return; }
  for (uint8_t i = 0; i < count; ++i) {
    if (tokens[i][0] == '\0') { reply("NAK", "-", "syntax"); return; }
  }
  char seq[6];
  if (count < 2 || !parseSeq(tokens[1], seq, sizeof seq)) { reply("NAK", "-", "syntax"); return; }
  const char *name = tokens[0];
  uint8_t args = count - 2;

  if (strcmp(name, "HELLO") == 0 && args == 0) {
    char what[48];
    snprintf(what, sizeof what, "HELLO %s %u watchdog_ms=%lu", NAME, (unsigned)VERSION, WATCHDOG_MS);
    ack(seq, what);
    return;
  }
  if (strcmp(name, "QUERY") == 0 && args == 0) { ack(seq, "QUERY"); return; }
  if (strcmp(name, "SET") == 0) {
    bool leftOk = args == 2 && (strcmp(tokens[2], "left=high") == 0 || strcmp(tokens[2], "left=low") == 0);
    bool rightOk = args == 2 && (strcmp(tokens[3], "right=high") == 0 || strcmp(tokens[3], "right=low") == 0);
    if (!leftOk || !rightOk) { reply("NAK", seq, "syntax"); return; }
    bool left = strcmp(tokens[2], "left=high") == 0;
    bool right = strcmp(tokens[3], "right=high") == 0;
    if (!left && !right) { reply("NAK", seq, "low_low"); return; }
    bool swap = (leftHigh != rightHigh) && (left != right) && (left != leftHigh);
    if (swap) { reply("NAK", seq, "swap"); return; }
    command(left, right);
    ack(seq, "SET");
    return;
  }
  if (strcmp(name, "HELLO") == 0 || strcmp(name, "QUERY") == 0) { reply("NAK", seq, "syntax"); return; }
  reply("NAK", seq, "unknown");
}

void watchdog() {
  if (WATCHDOG_MS == 0 || !acknowledged || (leftHigh && rightHigh)) return;
  if (millis() - lastAckMs > WATCHDOG_MS) command(true, true);
}

void setup() {
  // Written before attach(): the first pulse each servo gets already holds its surface high.
  leftServo.write(LEFT_HIGH_DEG);
  rightServo.write(RIGHT_HIGH_DEG);
  leftServo.attach(LEFT_PIN);
  rightServo.attach(RIGHT_PIN);
  command(true, true);
  Serial.begin(BAUD);
}

void loop() {
  watchdog();
  while (Serial.available() > 0) {
    int c = Serial.read();
    if (c < 0) break;
    if (c == '\r') continue;
    if (c != '\n') {
      if (lineLength < MAX_LINE) line[lineLength++] = (char)c;
      else overflow = true;
      continue;
    }
    handleLine(line, lineLength, overflow);
    lineLength = 0;
    overflow = false;
  }
}
