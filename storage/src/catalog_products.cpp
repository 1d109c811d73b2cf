// The catalog's products table (schema version 3): one row per probe with its products in their JSON
// form and every figure in a column of its own, so a day's series is read without parsing JSON.
#include <sqlite3.h>

#include <nlohmann/json.hpp>

#include "skyprobe/storage/catalog.hpp"
#include "sqlite_statement.hpp"

namespace skyprobe {

namespace {

using namespace catalog_sql;
using nlohmann::json;

// A figure and the column that holds it (named by its path in the products' JSON).
struct ValueFigure {
    const char* name;
    MeasuredValue& (*field)(SkyProducts&);
};

const ValueFigure kValueFigures[] = {
    {"illuminance.ghi_lx", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.ghi_lx; }},
    {"illuminance.dhi_lx", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.dhi_lx; }},
    {"illuminance.dni_lx", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.dni_lx; }},
    {"illuminance.dni_from_difference_lx",
     [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.dni_from_difference_lx; }},
    {"illuminance.dni_disagreement_fraction",
     [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.dni_disagreement_fraction; }},
    {"illuminance.vertical_lx.N", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.vertical_lx.N; }},
    {"illuminance.vertical_lx.E", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.vertical_lx.E; }},
    {"illuminance.vertical_lx.S", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.vertical_lx.S; }},
    {"illuminance.vertical_lx.W", [](SkyProducts& p) -> MeasuredValue& { return p.illuminance.vertical_lx.W; }},
    {"sun.azimuth_deg", [](SkyProducts& p) -> MeasuredValue& { return p.sun.azimuth_deg; }},
    {"sun.elevation_deg", [](SkyProducts& p) -> MeasuredValue& { return p.sun.elevation_deg; }},
    {"sun.illuminance_lx", [](SkyProducts& p) -> MeasuredValue& { return p.sun.illuminance_lx; }},
    {"sun.solid_angle_sr", [](SkyProducts& p) -> MeasuredValue& { return p.sun.solid_angle_sr; }},
    {"sun.ephemeris_offset_deg", [](SkyProducts& p) -> MeasuredValue& { return p.sun.ephemeris_offset_deg; }},
    {"sun.direct_share", [](SkyProducts& p) -> MeasuredValue& { return p.sun.direct_share; }},
    {"clouds.fraction", [](SkyProducts& p) -> MeasuredValue& { return p.clouds.fraction; }},
};
constexpr const char* kRgbName = "sun.rgb";
constexpr const char* kRgbColumns[] = {"sun.rgb.r", "sun.rgb.g", "sun.rgb.b"};
constexpr const char* kVisibleName = "sun.visible";
constexpr const char* kEphemerisColumns[] = {"sun.ephemeris_azimuth_deg", "sun.ephemeris_elevation_deg"};

// The figure columns, quoted and after `table` (e.g. "x."), in the order the statements bind and
// read them.
std::string figure_columns(const std::string& table = "") {
    std::string out;
    auto add = [&](const char* name) { out += (out.empty() ? "" : ", ") + table + "\"" + name + "\""; };
    for (const auto& f : kValueFigures) add(f.name);
    for (const char* c : kRgbColumns) add(c);
    add(kVisibleName);
    for (const char* c : kEphemerisColumns) add(c);
    return out;
}
constexpr int kFigureColumnCount = static_cast<int>(std::size(kValueFigures)) + 3 + 1 + 2;

// What limits the figures: the names of the lower bounds, and each missing figure's reason.
struct Limits {
    json lower_bounds = json::array();
    json not_available = json::object();
    template <class T>
    void note(const char* name, const Measured<T>& m) {
        if (!m.value)
            not_available[name] = m.na_reason;
        else if (m.lower_bound)
            lower_bounds.push_back(name);
    }
};

// Binds the figures from parameter `first` on; returns what limits them.
Limits bind_figures(Statement& s, int first, SkyProducts products) {
    Limits limits;
    int i = first;
    for (const auto& f : kValueFigures) {
        const MeasuredValue& m = f.field(products);
        s.bind_optional(i++, m.value);
        limits.note(f.name, m);
    }
    const MeasuredRgb& rgb = products.sun.rgb;
    for (std::size_t c = 0; c < 3; ++c)
        s.bind_optional(i++, rgb.value ? std::optional<double>((*rgb.value)[c]) : std::nullopt);
    limits.note(kRgbName, rgb);
    const MeasuredFlag& visible = products.sun.visible;
    s.bind_optional(i++, visible.value ? std::optional<std::int64_t>(*visible.value ? 1 : 0) : std::nullopt);
    limits.note(kVisibleName, visible);
    s.bind(i, products.sun.ephemeris_azimuth_deg).bind(i + 1, products.sun.ephemeris_elevation_deg);
    return limits;
}

template <class T>
Measured<T> measured_from(std::optional<T> value, const char* name, const json& lower_bounds, const json& na) {
    if (!value) {
        const auto it = na.find(name);
        return Measured<T>::not_available(it != na.end() && it->is_string() ? it->get<std::string>()
                                                                            : std::string("not recorded"));
    }
    bool lower = false;
    for (const auto& l : lower_bounds) lower = lower || (l.is_string() && l.get_ref<const std::string&>() == name);
    return Measured<T>::of(*value, lower);
}

json parse_small(const std::string& text, const char* empty) {
    if (text == empty) return json::parse(empty);
    return json::parse(text, nullptr, false);
}

// Reads the figures from column `first` on; the limits are the two columns after them.
SkyProducts read_figures(const Statement& s, int first) {
    const int limits_col = first + kFigureColumnCount;
    const json lower_bounds = parse_small(s.text(limits_col), "[]");
    const json na = parse_small(s.text(limits_col + 1), "{}");
    auto optional_real = [&](int col) { return s.is_null(col) ? std::nullopt : std::optional<double>(s.real(col)); };
    SkyProducts p;
    int i = first;
    for (const auto& f : kValueFigures) f.field(p) = measured_from(optional_real(i++), f.name, lower_bounds, na);
    std::optional<Rgb> rgb;
    if (!s.is_null(i)) rgb = Rgb{s.real(i), s.real(i + 1), s.real(i + 2)};
    i += 3;
    p.sun.rgb = measured_from(rgb, kRgbName, lower_bounds, na);
    p.sun.visible = measured_from(s.is_null(i) ? std::nullopt : std::optional<bool>(s.int64(i) != 0), kVisibleName,
                                  lower_bounds, na);
    ++i;
    p.sun.ephemeris_azimuth_deg = s.real(i++);
    p.sun.ephemeris_elevation_deg = s.real(i++);
    return p;
}

std::vector<std::string> parse_flags(const std::string& text) {
    std::vector<std::string> out;
    if (text == "[]") return out;
    const auto flags = json::parse(text, nullptr, false);
    if (flags.is_array())
        for (const auto& f : flags)
            if (f.is_string()) out.push_back(f.get<std::string>());
    return out;
}

}  // namespace

void Catalog::put_products(std::int64_t probe_id, const SkyProducts& products, double sun_apparent_elevation_deg,
                           UtcTime computed_at) {
    const std::string sql =
        "INSERT OR REPLACE INTO products (probe_id, computed_at_ns, products_json, error, "
        "sun_apparent_elevation_deg, " +
        figure_columns() + ", lower_bounds, not_available) VALUES (?, ?, ?, NULL, ?" +
        [] {
            std::string marks;
            for (int i = 0; i < kFigureColumnCount + 2; ++i) marks += ", ?";
            return marks;
        }() +
        ")";
    std::lock_guard lock(mutex_);
    Statement s(db_, sql.c_str(), path_);
    s.bind(1, probe_id).bind(2, to_ns(computed_at)).bind(3, json(products).dump()).bind(4, sun_apparent_elevation_deg);
    const Limits limits = bind_figures(s, 5, products);
    s.bind(5 + kFigureColumnCount, limits.lower_bounds.dump());
    s.bind(6 + kFigureColumnCount, limits.not_available.dump());
    s.run();
}

void Catalog::put_products_error(std::int64_t probe_id, const std::string& error, UtcTime computed_at) {
    std::lock_guard lock(mutex_);
    Statement s(
        db_, "INSERT OR REPLACE INTO products (probe_id, computed_at_ns, products_json, error) VALUES (?, ?, NULL, ?)",
        path_);
    s.bind(1, probe_id).bind(2, to_ns(computed_at)).bind(3, error.empty() ? std::string("unknown error") : error);
    s.run();
}

std::optional<ProductsRecord> Catalog::products_of(std::int64_t probe_id) const {
    std::lock_guard lock(mutex_);
    Statement s(db_,
                "SELECT computed_at_ns, products_json, error, sun_apparent_elevation_deg FROM products WHERE "
                "probe_id = ?",
                path_);
    s.bind(1, probe_id);
    if (!s.step()) return std::nullopt;
    ProductsRecord r;
    r.probe_id = probe_id;
    r.computed_at = from_ns(s.int64(0));
    r.sun_apparent_elevation_deg = s.real(3);
    if (s.is_null(1)) {
        r.error = s.text(2);
        return r;
    }
    try {
        r.products = json::parse(s.text(1)).get<SkyProducts>();
    } catch (const std::exception& e) {
        throw CatalogCorruptError("catalog " + path_.string() + ": the products of probe " + std::to_string(probe_id) +
                                  " do not read back: " + e.what());
    }
    return r;
}

std::vector<ProductsSeriesRow> Catalog::products_series(UtcTime from, UtcTime to) const {
    const std::string sql = "SELECT p.id, p.capture_start_ns, p.flags, p.frame_count, x.sun_apparent_elevation_deg, " +
                            figure_columns("x.") +
                            ", x.lower_bounds, x.not_available FROM products x JOIN probes p ON p.id = x.probe_id "
                            "WHERE x.products_json IS NOT NULL AND p.capture_start_ns >= ? AND p.capture_start_ns < ? "
                            "ORDER BY p.capture_start_ns, p.id";
    std::lock_guard lock(mutex_);
    Statement s(db_, sql.c_str(), path_);
    s.bind(1, to_ns(from)).bind(2, to_ns(to));
    std::vector<ProductsSeriesRow> out;
    while (s.step()) {
        ProductsSeriesRow r;
        r.probe_id = s.int64(0);
        r.capture_start = from_ns(s.int64(1));
        r.flags = parse_flags(s.text(2));
        r.frame_count = static_cast<int>(s.int64(3));
        r.sun_apparent_elevation_deg = s.real(4);
        r.products = read_figures(s, 5);
        out.push_back(std::move(r));
    }
    return out;
}

std::vector<BucketCount> Catalog::counts_per_bucket(Duration bucket) const {
    const std::int64_t bucket_ns = bucket.count();
    if (bucket_ns <= 0) throw std::invalid_argument("counts_per_bucket: the bucket must be positive");
    std::lock_guard lock(mutex_);
    // Floor division so instants before 1970 land in the right bucket too.
    Statement s(db_,
                "SELECT (p.capture_start_ns - ((p.capture_start_ns % ?1) + ?1) % ?1) / ?1 AS b, count(*), "
                "count(x.products_json) FROM probes p LEFT JOIN products x ON x.probe_id = p.id GROUP BY b ORDER BY b",
                path_);
    s.bind(1, bucket_ns);
    std::vector<BucketCount> out;
    while (s.step()) out.push_back({from_ns(s.int64(0) * bucket_ns), s.int64(1), s.int64(2)});
    return out;
}

}  // namespace skyprobe
