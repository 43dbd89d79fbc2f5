// A host stand-in for the Arduino Servo library: logs each call on stderr, in order.
#pragma once
#include <cstdint>
#include <cstdio>

class Servo {
 public:
  Servo() : id_(next_++) {}
  void write(int degrees) { std::fprintf(stderr, "servo%d write %d\n", id_, degrees); }
  uint8_t attach(int pin) {
    std::fprintf(stderr, "servo%d attach %d\n", id_, pin);
    return 0;
  }

 private:
  inline static int next_ = 0;
  int id_;
};
