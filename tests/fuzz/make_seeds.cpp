// Writes the fuzz targets' seed corpora, each a handful of well-formed inputs made by the
// project's own writers (so they follow the code as it changes): make_seeds OUT_DIR writes
// OUT_DIR/<target>/seed_<n> for every target of tests/fuzz. Zone files and the example config
// are copied in by tests/fuzz/run.sh from the system and the tree.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/ptpip_wire.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/config/config.hpp"

namespace {

namespace fs = std::filesystem;
namespace ptp = skyprobe::emulator::ptp;
using Bytes = std::vector<std::uint8_t>;

class CorpusWriter {
public:
    CorpusWriter(const fs::path& root, const std::string& target) : dir_(root / target) {
        fs::create_directories(dir_);
    }
    void add(const std::string& bytes) {
        std::ofstream out(dir_ / ("seed_" + std::to_string(next_++)), std::ios::binary | std::ios::trunc);
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    }
    void add(const Bytes& bytes) { add(std::string(bytes.begin(), bytes.end())); }

private:
    fs::path dir_;
    int next_ = 0;
};

void config_seeds(const fs::path& root) {
    CorpusWriter w(root, "config");
    skyprobe::DaemonConfig c;
    c.site.site.latitude_deg = 47.37;
    c.site.site.longitude_deg = 8.54;
    w.add(skyprobe::to_json(c).dump(2));
    c.site.time_zone = "Europe/Zurich";
    c.storage.max_age_days = 30;
    c.camera.max_iso = 1600;
    c.clock.speed = 60.0;
    c.clock.start = skyprobe::parse_iso8601("2026-06-21T03:00:00Z");
    skyprobe::MqttConfig mqtt;
    mqtt.host = "127.0.0.1";
    c.mqtt = mqtt;
    c.products.ground_albedo = 0.2;
    w.add(skyprobe::to_json(c).dump());
}

void calibration_seeds(const fs::path& root) {
    CorpusWriter w(root, "calibration");
    skyprobe::ManualClock clock(skyprobe::parse_iso8601("2026-06-21T12:00:00Z"));
    skyprobe::SimRigConfig rig = skyprobe::SimRigConfig::with_size(60, 40);
    const skyprobe::SimulatedCamera camera(skyprobe::SceneConfig{}, rig, clock);
    skyprobe::Calibration c = camera.true_calibration();
    w.add(skyprobe::to_json(c).dump(2));
    c.horizon_min_elevation_deg.assign(360, 5.0);
    c.noise.per_iso = {{100, 1.0, 2.0}, {400, 0.25, 2.5}};
    w.add(skyprobe::to_json(c).dump());
}

void posix_rule_seeds(const fs::path& root) {
    CorpusWriter w(root, "posix_tz_rule");
    for (const char* rule : {"UTC0", "CET-1CEST,M3.5.0,M10.5.0/3", "<+0330>-3:30", "NST3:30NDT,M3.2.0,M11.1.0",
                             "AEST-10AEDT,M10.1.0,M4.1.0/3", "EST5EDT,J60/2,J300/2", "<-03>3<-02>,M3.5.0/-2,M10.5.0/-1",
                             "XXX-1YYY,0/0,365/25", "IST-2IDT,M3.4.4/26,M10.5.0"}) {
        w.add(std::string(rule));
    }
}

// An initiator's command connection: InitCommandRequest, then transactions (a data phase for
// SetDevicePropValue), as libgphoto2's ptp2 driver sends them.
class SessionBytes {
public:
    SessionBytes() {
        ptp::Writer req;
        for (int i = 0; i < 16; ++i) req.u8(static_cast<std::uint8_t>(i));
        req.ucs2z("fuzz").u32(0x00010000);
        append(ptp::packet(ptp::kInitCommandRequest, req.data()));
    }
    SessionBytes& op(std::uint16_t code, const std::vector<std::uint32_t>& params = {}) {
        ptp::Writer w;
        w.u32(1).u16(code).u32(++transaction_);
        for (const auto p : params) w.u32(p);
        append(ptp::packet(ptp::kCmdRequest, w.data()));
        return *this;
    }
    SessionBytes& set_property(std::uint16_t code, const Bytes& value) {
        ptp::Writer w;
        w.u32(2).u16(ptp::kSetDevicePropValue).u32(++transaction_).u32(code);
        append(ptp::packet(ptp::kCmdRequest, w.data()));
        ptp::Writer start;
        start.u32(transaction_).u64(value.size());
        append(ptp::packet(ptp::kStartData, start.data()));
        ptp::Writer end;
        end.u32(transaction_).bytes(value);
        append(ptp::packet(ptp::kEndData, end.data()));
        return *this;
    }
    SessionBytes& ping() {
        append(ptp::packet(ptp::kPing, {}));
        return *this;
    }
    const Bytes& bytes() const { return bytes_; }

private:
    void append(const Bytes& b) { bytes_.insert(bytes_.end(), b.begin(), b.end()); }
    Bytes bytes_;
    std::uint32_t transaction_ = 0;
};

void ptpip_seeds(const fs::path& root) {
    CorpusWriter w(root, "ptpip");
    w.add(SessionBytes().op(ptp::kGetDeviceInfo).op(ptp::kOpenSession).op(ptp::kGetStorageIDs).bytes());
    w.add(SessionBytes()
              .op(ptp::kOpenSession)
              .op(ptp::kGetStorageInfo, {ptp::kStorageId})
              .op(ptp::kGetDevicePropDesc, {ptp::kExposureTime})
              .op(ptp::kGetDevicePropValue, {ptp::kFNumber})
              .ping()
              .op(ptp::kCloseSession)
              .bytes());
    ptp::Writer shutter;
    shutter.u32(100);  // 1/100 s in PTP's 0.0001 s units
    ptp::Writer iso;
    iso.u16(400);
    w.add(SessionBytes()
              .op(ptp::kOpenSession)
              .set_property(ptp::kExposureTime, shutter.data())
              .set_property(ptp::kExposureIndex, iso.data())
              .op(ptp::kInitiateCapture, {0, ptp::kFormatDng})
              .bytes());
    w.add(SessionBytes()
              .op(ptp::kOpenSession)
              .op(ptp::kGetNumObjects, {0xFFFFFFFF})
              .op(ptp::kGetObjectHandles, {0xFFFFFFFF})
              .op(ptp::kGetObjectInfo, {1})
              .op(ptp::kGetObject, {1})
              .op(ptp::kDeleteObject, {1})
              .bytes());
    ptp::Writer event;
    event.u32(1);
    w.add(ptp::packet(ptp::kInitEventRequest, event.data()));
}

void choice_seeds(const fs::path& root) {
    CorpusWriter w(root, "gphoto2_choices");
    for (const char* c : {"1/8000", "0.0100s", "0,0100s", "30", "2.5", "30\"", "1/3 sec", "f/5.6", "f8", "5,6",
                          "ISO 400", "iso6400", "Auto", "bulb", " 1/125 "}) {
        w.add(std::string(c));
    }
}

void range_seeds(const fs::path& root) {
    CorpusWriter w(root, "http_range");
    for (const auto& [size, header] : std::vector<std::pair<std::uint64_t, std::string>>{
             {1000, "bytes=0-99"},
             {1000, "bytes=-100"},
             {1000, "bytes=900-"},
             {1000, "bytes=0-0,10-19,-5"},
             {5, "bytes=0-1,3-4"},
             {0, "bytes=0-"},
             {1u << 20, "bytes=0-99, 200-299 ,400-"},
             {100, "bytes=99-18446744073709551615"}}) {
        std::string bytes(sizeof size, '\0');
        std::memcpy(bytes.data(), &size, sizeof size);
        w.add(bytes + header);
    }
}

void query_seeds(const fs::path& root) {
    CorpusWriter w(root, "http_query");
    for (const char* q : {"id=42", "date=2026-06-21", "from=2026-06-21T00:00:00Z&to=2026-06-22T00:00:00%2B02:00",
                          "cursor=63313a313738323030303030303030303030303030303a3432", "from=9999-12-31T23:59:59Z",
                          "date=2026-02-30", "id=0", "id=1&id=2", "nope=1", "from=2026-06-21T12:00:00.5-01:30"}) {
        w.add(std::string(q));
    }
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: make_seeds OUT_DIR\n");
        return 64;
    }
    const fs::path root = argv[1];
    config_seeds(root);
    calibration_seeds(root);
    posix_rule_seeds(root);
    ptpip_seeds(root);
    choice_seeds(root);
    range_seeds(root);
    query_seeds(root);
    fs::create_directories(root / "tzif");  // filled by run.sh from the system's zoneinfo
    return 0;
}
