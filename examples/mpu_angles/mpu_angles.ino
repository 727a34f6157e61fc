// rig's text example: an MPU6050 on Wire, calibrated by its offset registers while still, then
// roll and pitch (degrees) from gravity alone and from a complementary filter, one line per
// sample at 100 Hz, 115200 baud: "roll_acc roll pitch_acc pitch". Its description for rig is
// examples/mpu_angles.toml.
#include "mpu_tilt.h"

Tilt tilt;

void setup() {
  Serial.begin(115200);
  Serial.println(F("# mpu_angles: calibrating, keep still"));
  if (!mpu_begin()) {
    Serial.println(F("# no MPU6050 at 0x68"));
    for (;;) {}
  }
  mpu_calibrate(MPU_RATE_HZ);  // one second
  Serial.println(F("# roll_acc roll pitch_acc pitch"));
}

void printAngle(float deg, char end) {
  Serial.print(deg, 2);
  Serial.print(end);
}

void loop() {
  MpuSample s;
  mpu_next(&s);
  tilt_update(&tilt, &s);
  printAngle(tilt.roll_acc, ' ');
  printAngle(tilt.roll, ' ');
  printAngle(tilt.pitch_acc, ' ');
  Serial.print(tilt.pitch, 2);
  Serial.println();
}
