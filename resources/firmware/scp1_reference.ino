// SCP/1 reference firmware (resources/firmware/SCP1.md) for an Arduino Mega with step/dir
// drivers and the AccelStepper library. Joints 1..N; positions in motor steps; limits in deg.
// Not a motion controller for production: no acceleration tuning, no limit switches beyond
// the soft limits, homing takes the current position as zero.
#include <AccelStepper.h>
#include <EEPROM.h>

const char *NAME = "scp1-reference";
const char *VERSION = "1.0";
const int JOINTS = 5;
const int STEP_PINS[JOINTS] = {2, 4, 6, 8, 10};
const int DIR_PINS[JOINTS] = {3, 5, 7, 9, 11};

struct JointSettings { float spd, minDeg, maxDeg, vmax; };
JointSettings settings[JOINTS];
AccelStepper motors[JOINTS] = {
  AccelStepper(AccelStepper::DRIVER, 2, 3), AccelStepper(AccelStepper::DRIVER, 4, 5),
  AccelStepper(AccelStepper::DRIVER, 6, 7), AccelStepper(AccelStepper::DRIVER, 8, 9),
  AccelStepper(AccelStepper::DRIVER, 10, 11)};

enum State { IDLE, RUN, HOLD, ALARM };
State state = ALARM;
int alarmCode = 6;  // not homed since power-up
bool waiting = false;  // a W is waiting for the motion to end
char line[82];
int length = 0;

void banner() {
  Serial.print("SCP/1 "); Serial.print(NAME); Serial.print(" "); Serial.print(VERSION);
  Serial.print(" joints="); Serial.print(JOINTS); Serial.println(" ['$' for help]");
}

void ok() { Serial.println("ok"); }
void error(int code) { Serial.print("error:"); Serial.println(code); }

void defaults() {
  for (int j = 0; j < JOINTS; j++) settings[j] = {100.0, -150.0, 150.0, 30.0};
}

void softReset() {
  bool moving = false;
  for (int j = 0; j < JOINTS; j++) {
    moving |= motors[j].distanceToGo() != 0;
    motors[j].setCurrentPosition(0);
    motors[j].moveTo(0);
  }
  state = ALARM; alarmCode = moving ? 3 : 6; waiting = false;
  banner();
}

bool parseSteps(char *text, long *values) {
  for (int j = 0; j < JOINTS; j++) {
    char *end;
    while (*text == ' ') text++;
    if (*text == 0) return false;
    values[j] = strtol(text, &end, 10);
    if (end == text || (*end != ' ' && *end != 0)) return false;
    text = end;
  }
  while (*text == ' ') text++;
  return *text == 0;
}

int countNumbers(char *text) {
  int count = 0; bool inNumber = false;
  for (; *text; text++) {
    if (*text != ' ' && !inNumber) { count++; inNumber = true; }
    if (*text == ' ') inNumber = false;
  }
  return count;
}

void move(char *args, bool relative) {
  if (state == ALARM) { error(9); return; }
  if (state != IDLE) { error(8); return; }
  long target[JOINTS];
  if (countNumbers(args) != JOINTS) { error(3); return; }
  if (!parseSteps(args, target)) { error(2); return; }
  for (int j = 0; j < JOINTS; j++) {
    if (relative) target[j] += motors[j].currentPosition();
    float deg = target[j] / settings[j].spd;
    if (deg < settings[j].minDeg || deg > settings[j].maxDeg) { error(4); return; }
  }
  for (int j = 0; j < JOINTS; j++) {
    motors[j].setMaxSpeed(settings[j].vmax * settings[j].spd);
    motors[j].setAcceleration(2 * settings[j].vmax * settings[j].spd);
    motors[j].moveTo(target[j]);
  }
  state = RUN;
  ok();
}

void status() {
  const char *names[] = {"Idle", "Run", "Hold", "Alarm"};
  Serial.print("<"); Serial.print(names[state]); Serial.print("|MPos:");
  for (int j = 0; j < JOINTS; j++) {
    if (j) Serial.print(",");
    Serial.print(motors[j].currentPosition());
  }
  Serial.println(">");
  ok();
}

void listSettings() {
  for (int j = 0; j < JOINTS; j++) {
    Serial.print("$"); Serial.print(j + 1); Serial.print(".spd="); Serial.println(settings[j].spd, 4);
    Serial.print("$"); Serial.print(j + 1); Serial.print(".min="); Serial.println(settings[j].minDeg, 4);
    Serial.print("$"); Serial.print(j + 1); Serial.print(".max="); Serial.println(settings[j].maxDeg, 4);
    Serial.print("$"); Serial.print(j + 1); Serial.print(".vmax="); Serial.println(settings[j].vmax, 4);
  }
  ok();
}

void setSetting(char *text) {
  int joint; char key[8]; float value;
  if (sscanf(text, "$%d.%7[a-z]=", &joint, key) != 2 || joint < 1 || joint > JOINTS || state == RUN) {
    error(5); return;
  }
  value = atof(strchr(text, '=') + 1);
  JointSettings &s = settings[joint - 1];
  if (!strcmp(key, "spd") && value > 0) s.spd = value;
  else if (!strcmp(key, "min")) s.minDeg = value;
  else if (!strcmp(key, "max")) s.maxDeg = value;
  else if (!strcmp(key, "vmax") && value > 0) s.vmax = value;
  else { error(5); return; }
  EEPROM.put(0, settings);
  ok();
}

void stopNow() {
  for (int j = 0; j < JOINTS; j++) {
    motors[j].setCurrentPosition(motors[j].currentPosition());  // discards the rest
  }
  if (state == RUN || state == HOLD) state = IDLE;
  if (waiting) { waiting = false; ok(); }
  ok();
}

void command(char *text) {
  if (strlen(text) > 80) { error(6); return; }
  if (!strcmp(text, "?")) status();
  else if (!strcmp(text, "$$")) listSettings();
  else if (!strcmp(text, "$")) { Serial.println("[HLP:$$ $<j>.<key>=<v> $I $X ? MA MR W H ! ~ S ^X]"); ok(); }
  else if (!strcmp(text, "$I")) { Serial.print("[VER:"); Serial.print(NAME); Serial.print(" "); Serial.print(VERSION); Serial.println("]"); Serial.print("[JOINTS:"); Serial.print(JOINTS); Serial.println("]"); ok(); }
  else if (!strcmp(text, "$X")) { if (state == ALARM) state = IDLE; ok(); }
  else if (text[0] == '$' && strchr(text, '=')) setSetting(text);
  else if (!strncmp(text, "MA", 2)) move(text + 2, false);
  else if (!strncmp(text, "MR", 2)) move(text + 2, true);
  else if (!strcmp(text, "W")) { if (state == RUN || state == HOLD) waiting = true; else ok(); }
  else if (!strcmp(text, "H")) { if (state == RUN) { error(8); return; }
    for (int j = 0; j < JOINTS; j++) motors[j].setCurrentPosition(0);
    state = IDLE; ok(); }
  else if (!strcmp(text, "!")) { if (state == RUN) state = HOLD; ok(); }
  else if (!strcmp(text, "~")) { if (state == HOLD) state = RUN; ok(); }
  else if (!strcmp(text, "S")) stopNow();
  else error(1);
}

void setup() {
  Serial.begin(115200);
  EEPROM.get(0, settings);
  if (!(settings[0].spd > 0)) defaults();
  banner();
}

void loop() {
  while (Serial.available()) {
    char c = Serial.read();
    if (c == 0x18) { length = 0; softReset(); continue; }
    if (c == '\r') continue;
    if (c == '\n') { line[length] = 0; if (length) command(line); length = 0; continue; }
    if (length < 81) line[length++] = c; else length = 81;
  }
  if (state == RUN) {
    bool moving = false;
    for (int j = 0; j < JOINTS; j++) moving |= motors[j].run();
    if (!moving) { state = IDLE; if (waiting) { waiting = false; ok(); } }
  }
}
