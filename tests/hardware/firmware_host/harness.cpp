// Runs vf_friction.ino on the host: stdin is a PROTOCOL.md example session
// ("> line" sends a line, "~ N s" lets N seconds pass), stdout is what the sketch writes.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

static unsigned long fake_ms = 0;
unsigned long millis() { return fake_ms; }

struct FakeSerial {
  std::string in;
  size_t pos = 0;
  void begin(unsigned long) {}
  int available() { return static_cast<int>(in.size() - pos); }
  int read() { return pos < in.size() ? static_cast<unsigned char>(in[pos++]) : -1; }
  size_t write(const uint8_t *bytes, size_t n) {
    std::fwrite(bytes, 1, n, stdout);
    std::fflush(stdout);
    return n;
  }
} Serial;

#include "vf_friction.ino"

int main() {
  setup();
  char buffer[512];
  while (std::fgets(buffer, sizeof buffer, stdin)) {
    std::string text(buffer);
    if (!text.empty() && text.back() == '\n') text.pop_back();
    if (text.rfind("~ ", 0) == 0) {
      fake_ms += static_cast<unsigned long>(std::atof(text.c_str() + 2) * 1000.0 + 0.5);
    } else if (text.rfind(">", 0) == 0) {
      Serial.in += (text.size() > 2 ? text.substr(2) : std::string()) + "\n";
    }
    loop();
  }
  return 0;
}
