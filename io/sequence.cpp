#include "io/sequence.hpp"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "io/association.hpp"
#include "io/file_util.hpp"
#include "io/image_io.hpp"
#include "io/text_parse.hpp"

namespace vscan {

namespace fs = std::filesystem;

namespace {

std::string stamp_name(double timestamp) {
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%.6f", timestamp);
    return buffer;
}

bool looks_like_depth(std::string_view path) {
    return path.find("depth") != std::string_view::npos;
}

double parse_stamp(const std::string& file, size_t line, std::string_view token) {
    const auto value = io_detail::parse_double(token);
    if (!value || !std::isfinite(*value)) {
        throw io_detail::parse_error(file, line,
                                     "'" + std::string(token) + "' is not a valid timestamp");
    }
    return *value;
}

/// An association line with where it came from, for the warnings about the list as a whole.
struct NumberedEntry {
    FrameEntry entry;
    size_t line = 0;
};

std::vector<NumberedEntry> parse_numbered_associations(std::istream& in, const std::string& file) {
    std::vector<NumberedEntry> entries;
    const auto entry = [&](const std::vector<std::string_view>& tokens, size_t number) {
        FrameEntry e;
        e.rgb_timestamp = parse_stamp(file, number, tokens[0]);
        e.rgb_path = std::string(tokens[1]);
        e.depth_timestamp = parse_stamp(file, number, tokens[2]);
        e.depth_path = std::string(tokens[3]);
        if (looks_like_depth(e.rgb_path) && !looks_like_depth(e.depth_path)) {
            std::swap(e.rgb_path, e.depth_path);
            std::swap(e.rgb_timestamp, e.depth_timestamp);
        }
        entries.push_back({std::move(e), number});
    };
    io_detail::for_each_record(in, file, 4, "'t_rgb rgb_file t_depth depth_file'", entry);
    return entries;
}

/// Collects the warnings of one list, printing at most a few of each kind in full so a
/// shuffled 10000-line file does not bury the rest.
class ListWarnings {
  public:
    explicit ListWarnings(std::vector<std::string>& out) : out_(out) {}
    void add(const std::string& kind, const std::string& message) {
        if (++count_[kind] <= kShown) out_.push_back(message);
    }
    void finish(const std::string& file) {
        for (const auto& [kind, n] : count_) {
            if (n > kShown) {
                out_.push_back(file + ": " + std::to_string(n - kShown) + " more " + kind);
            }
        }
    }

  private:
    static constexpr size_t kShown = 5;
    std::vector<std::string>& out_;
    std::map<std::string, size_t> count_;
};

/// A second line with the same timestamp as an earlier one is dropped (the earlier wins):
/// two frames at one instant would be fused twice or matched to the wrong partner.
template <class T, class Stamp, class Line>
void drop_duplicate_stamps(std::vector<T>& list, const std::string& file, Stamp stamp, Line line,
                           const char* order_note, std::vector<std::string>& warnings) {
    ListWarnings w(warnings);
    std::map<double, size_t> first_line;
    std::vector<T> kept;
    kept.reserve(list.size());
    double previous = -std::numeric_limits<double>::infinity();
    for (T& item : list) {
        const auto [it, fresh] = first_line.emplace(stamp(item), line(item));
        if (!fresh) {
            w.add("duplicate lines ignored", file + ":" + std::to_string(line(item)) +
                                                 ": timestamp " + stamp_name(stamp(item)) +
                                                 " repeats line " + std::to_string(it->second) +
                                                 "; this line is ignored");
            continue;
        }
        if (stamp(item) < previous) {
            w.add("lines out of time order", file + ":" + std::to_string(line(item)) +
                                                 ": timestamp " + stamp_name(stamp(item)) +
                                                 " is earlier than the line before (" +
                                                 stamp_name(previous) + "; " + order_note + ")");
        }
        previous = stamp(item);
        kept.push_back(std::move(item));
    }
    w.finish(file);
    list = std::move(kept);
}

std::string resolve(const std::string& directory, const std::string& path) {
    const fs::path p(path);
    return p.is_absolute() ? path : (fs::path(directory) / p).string();
}

std::string size_text(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

void check_size(int width, int height, const Intrinsics& k, const std::string& path,
                const char* verb) {
    if (width != k.width || height != k.height) {
        throw std::runtime_error("image '" + path + "' " + verb + " " + size_text(width, height) +
                                 " but the camera is " + size_text(k.width, k.height));
    }
}

template <class T>
void check_size(const Image<T>& image, const Intrinsics& k, const std::string& path) {
    check_size(image.width, image.height, k, path, "is");
}

/// A PNG's header is checked against the camera before decoding, so a file that declares an
/// absurd size costs a 24-byte read instead of a giant allocation.
void check_declared_size(const Intrinsics& k, const std::string& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return;  // the decoder says what is wrong
    if (const auto size = read_png_size(path)) {
        check_size(size->width, size->height, k, path, "declares");
    }
}

std::string file_list_text(const char* title,
                           const std::vector<std::pair<double, std::string>>& list) {
    std::string text = std::string("# ") + title + "\n# file: 'vscan'\n# timestamp filename\n";
    for (const auto& [stamp, file] : list) text += stamp_name(stamp) + " " + file + "\n";
    return text;
}

}  // namespace

std::vector<StampedFile> parse_file_list(std::istream& in, const std::string& name) {
    std::vector<StampedFile> list;
    const auto entry = [&](const std::vector<std::string_view>& tokens, size_t number) {
        list.push_back({parse_stamp(name, number, tokens[0]), std::string(tokens[1]), number});
    };
    io_detail::for_each_record(in, name, 2, "'timestamp filename'", entry);
    return list;
}

std::vector<FrameEntry> parse_associations(std::istream& in, const std::string& name) {
    std::vector<FrameEntry> entries;
    for (NumberedEntry& e : parse_numbered_associations(in, name)) {
        entries.push_back(std::move(e.entry));
    }
    return entries;
}

// ---------------------------------------------------------------------------------------------
// TumSequence

TumSequence::TumSequence(const std::string& directory, const SequenceOptions& options)
    : directory_(directory), options_(options) {
    std::error_code ec;
    if (!fs::is_directory(directory_, ec)) {
        throw std::runtime_error("sequence directory '" + directory_ + "' does not exist");
    }
    if (!(options_.depth_scale > 0) || !std::isfinite(options_.depth_scale)) {
        throw std::invalid_argument("depth scale " + std::to_string(options_.depth_scale) +
                                    " must be positive");
    }

    // Camera: explicit intrinsics, else a named preset, else the directory name, else tum-fr1.
    if (options_.intrinsics) {
        if (!options_.intrinsics->unmirrored().is_valid()) {
            throw std::invalid_argument("intrinsics for '" + directory_ + "' are not valid");
        }
        intrinsics_ = *options_.intrinsics;
        camera_name_ = "custom";
    } else if (!options_.camera.empty()) {
        const auto preset = camera_preset(options_.camera);
        if (!preset) {
            throw std::invalid_argument("unknown camera preset '" + options_.camera +
                                        "' (known: " + camera_preset_names() + ")");
        }
        intrinsics_ = *preset;
        camera_name_ = options_.camera;
        color_registered_ = camera_color_registered(options_.camera);
    } else {
        const std::string absolute = fs::weakly_canonical(fs::absolute(directory_)).string();
        if (const auto detected = detect_camera_preset(absolute)) {
            intrinsics_ = *camera_preset(*detected);
            camera_name_ = *detected + " (detected)";
            color_registered_ = camera_color_registered(*detected);
        } else {
            intrinsics_ = *camera_preset("tum-fr1");
            camera_name_ = "tum-fr1 (default)";
        }
    }

    // A negative focal length flips that axis of the camera frame: the pipeline works on the
    // unmirrored pinhole, and the outputs are converted back (axis_signs()).
    axis_signs_ = intrinsics_.axis_signs();
    intrinsics_ = intrinsics_.unmirrored();

    const fs::path dir(directory_);
    const std::string associations = (dir / "associations.txt").string();
    if (fs::exists(associations, ec)) {
        std::ifstream in = io_detail::open_for_reading(associations, "association list");
        auto numbered = parse_numbered_associations(in, associations);
        drop_duplicate_stamps(
            numbered, associations, [](const NumberedEntry& e) { return e.entry.depth_timestamp; },
            [](const NumberedEntry& e) { return e.line; }, "frames are used in file order",
            warnings_);
        for (NumberedEntry& e : numbered) entries_.push_back(std::move(e.entry));
    } else {
        const std::string depth_list = (dir / "depth.txt").string();
        const std::string rgb_list = (dir / "rgb.txt").string();
        if (!fs::exists(depth_list, ec)) {
            throw std::runtime_error("sequence directory '" + directory_ +
                                     "' has neither associations.txt nor depth.txt");
        }
        auto read_list = [&](const std::string& file, const char* what) {
            std::ifstream in = io_detail::open_for_reading(file, what);
            auto list = parse_file_list(in, file);
            drop_duplicate_stamps(
                list, file, [](const StampedFile& f) { return f.timestamp; },
                [](const StampedFile& f) { return f.line; }, "the list is sorted on reading",
                warnings_);
            return list;
        };
        const auto depth = read_list(depth_list, "depth list");
        // No rgb.txt, or one without entries: a depth-only recording.
        const auto rgb = fs::exists(rgb_list, ec) ? read_list(rgb_list, "colour list")
                                                  : std::vector<StampedFile>{};
        if (rgb.empty()) {
            // A depth-only recording (the synthetic writer without colour): no association.
            for (const StampedFile& d : depth) {
                FrameEntry e;
                e.depth_timestamp = e.rgb_timestamp = d.timestamp;
                e.depth_path = d.path;
                entries_.push_back(std::move(e));
            }
            std::stable_sort(entries_.begin(), entries_.end(),
                             [](const FrameEntry& a, const FrameEntry& b) {
                                 return a.depth_timestamp < b.depth_timestamp;
                             });
        } else {
            std::vector<double> rgb_stamps, depth_stamps;
            for (const StampedFile& f : rgb) rgb_stamps.push_back(f.timestamp);
            for (const StampedFile& f : depth) depth_stamps.push_back(f.timestamp);
            for (const auto& [i, j] :
                 associate(rgb_stamps, depth_stamps, options_.max_time_difference)) {
                FrameEntry e;
                e.rgb_timestamp = rgb[i].timestamp;
                e.rgb_path = rgb[i].path;
                e.depth_timestamp = depth[j].timestamp;
                e.depth_path = depth[j].path;
                entries_.push_back(std::move(e));
            }
            if (entries_.empty() && !depth.empty()) {
                // Say how far apart the lists are: usually a clock offset or the wrong file.
                const auto [d0, d1] = std::minmax_element(depth_stamps.begin(), depth_stamps.end());
                const auto [r0, r1] = std::minmax_element(rgb_stamps.begin(), rgb_stamps.end());
                throw std::runtime_error(
                    "sequence '" + directory_ + "' has no frames: no rgb.txt stamp (" +
                    stamp_name(*r0) + " .. " + stamp_name(*r1) + ") is within " +
                    std::to_string(options_.max_time_difference) + " s of a depth.txt stamp (" +
                    stamp_name(*d0) + " .. " + stamp_name(*d1) + ")");
            }
        }
    }
    if (entries_.empty()) {
        throw std::runtime_error("sequence '" + directory_ +
                                 "' has no frames (no rgb/depth pairs within " +
                                 std::to_string(options_.max_time_difference) + " s)");
    }

    if (options_.first_frame < 0) {
        throw std::invalid_argument("first frame " + std::to_string(options_.first_frame) +
                                    " is negative");
    }
    if (size_t(options_.first_frame) >= entries_.size()) {
        throw std::invalid_argument("first frame " + std::to_string(options_.first_frame) +
                                    " is past the end of '" + directory_ + "' (" +
                                    std::to_string(entries_.size()) + " frames)");
    }
    entries_.erase(entries_.begin(), entries_.begin() + options_.first_frame);
    if (options_.max_frames >= 0 && size_t(options_.max_frames) < entries_.size()) {
        entries_.resize(size_t(options_.max_frames));
    }
    if (entries_.empty()) {
        throw std::invalid_argument("max frames 0 leaves no frames of '" + directory_ + "'");
    }

    const std::string groundtruth = (dir / "groundtruth.txt").string();
    if (fs::exists(groundtruth, ec)) groundtruth_ = read_trajectory(groundtruth);
}

DepthImage TumSequence::load_depth(size_t i) const {
    if (i >= entries_.size()) {
        throw std::out_of_range("frame " + std::to_string(i) + " of '" + directory_ +
                                "' is out of range (" + std::to_string(entries_.size()) +
                                " frames)");
    }
    const std::string depth_path = resolve(directory_, entries_[i].depth_path);
    check_declared_size(intrinsics_, depth_path);
    DepthImage depth = read_depth(depth_path, options_.depth_scale);
    check_size(depth, intrinsics_, depth_path);
    return depth;
}

Frame TumSequence::load(size_t i) const {
    Frame frame;
    frame.depth = load_depth(i);  // checks i
    const FrameEntry& e = entries_[i];
    frame.index = int(i);
    frame.timestamp = e.depth_timestamp;
    if (!e.rgb_path.empty()) {
        const std::string rgb_path = resolve(directory_, e.rgb_path);
        check_declared_size(intrinsics_, rgb_path);
        frame.color = read_rgb(rgb_path);
        check_size(frame.color, intrinsics_, rgb_path);
    }
    return frame;
}

// ---------------------------------------------------------------------------------------------
// Prefetcher

struct Prefetcher::State {
    const TumSequence& sequence;
    size_t capacity;
    std::mutex mutex;
    std::condition_variable not_full, not_empty;
    std::deque<Item> queue;
    bool stopping = false;
    bool finished = false;
    std::thread worker;
    size_t first;

    State(const TumSequence& s, size_t depth, size_t start)
        : sequence(s), capacity(std::max<size_t>(1, depth)), first(start) {}

    void run() {
        for (size_t i = first; i < sequence.size(); ++i) {
            {
                std::unique_lock lock(mutex);
                not_full.wait(lock, [&] { return stopping || queue.size() < capacity; });
                if (stopping) break;
            }
            Item item;  // decoded outside the lock so the consumer never waits on a PNG
            item.index = i;
            try {
                item.frame = sequence.load(i);
            } catch (const std::exception& e) {
                item.error = e.what();
            }
            {
                std::lock_guard lock(mutex);
                queue.push_back(std::move(item));
            }
            not_empty.notify_one();
        }
        {
            std::lock_guard lock(mutex);
            finished = true;
        }
        not_empty.notify_all();
    }
};

Prefetcher::Prefetcher(const TumSequence& sequence, size_t queue_depth, size_t first)
    : state_(std::make_unique<State>(sequence, queue_depth, first)) {
    state_->worker = std::thread([s = state_.get()] { s->run(); });
}

Prefetcher::~Prefetcher() { stop(); }

std::optional<Prefetcher::Item> Prefetcher::next() {
    std::unique_lock lock(state_->mutex);
    state_->not_empty.wait(
        lock, [&] { return state_->stopping || state_->finished || !state_->queue.empty(); });
    if (state_->stopping || state_->queue.empty()) return std::nullopt;
    Item item = std::move(state_->queue.front());
    state_->queue.pop_front();
    lock.unlock();
    state_->not_full.notify_one();
    return item;
}

void Prefetcher::stop() {
    {
        std::lock_guard lock(state_->mutex);
        state_->stopping = true;
    }
    state_->not_full.notify_all();
    state_->not_empty.notify_all();
    if (state_->worker.joinable()) state_->worker.join();
}

// ---------------------------------------------------------------------------------------------
// TumSequenceWriter

TumSequenceWriter::TumSequenceWriter(const std::string& directory, double depth_scale)
    : directory_(directory), depth_scale_(depth_scale) {
    if (!(depth_scale_ > 0) || !std::isfinite(depth_scale_)) {
        throw std::invalid_argument("depth scale " + std::to_string(depth_scale_) +
                                    " must be positive");
    }
    ensure_writable_directory(directory_);
    ensure_writable_directory((fs::path(directory_) / "depth").string());
}

std::string TumSequenceWriter::write_frame(double timestamp, const DepthImage& depth,
                                           const ColorImage& color) {
    if (!color.empty() && (color.width != depth.width || color.height != depth.height)) {
        throw std::invalid_argument("colour image " + size_text(color.width, color.height) +
                                    " and depth image " + size_text(depth.width, depth.height) +
                                    " of frame " + stamp_name(timestamp) + " differ in size");
    }
    const std::string name = stamp_name(timestamp) + ".png";
    const fs::path dir(directory_);

    const std::string depth_file = "depth/" + name;
    write_png16((dir / depth_file).string(), depth_to_raw(depth, depth_scale_));
    depth_.emplace_back(timestamp, depth_file);
    if (!color.empty()) {
        if (rgb_.empty()) ensure_writable_directory((dir / "rgb").string());
        const std::string rgb_file = "rgb/" + name;
        write_rgb_png((dir / rgb_file).string(), color);
        rgb_.emplace_back(timestamp, rgb_file);
    }
    return name;
}

void TumSequenceWriter::finish(const Trajectory& groundtruth) {
    auto by_time = [](const auto& a, const auto& b) { return a.first < b.first; };
    std::stable_sort(rgb_.begin(), rgb_.end(), by_time);
    std::stable_sort(depth_.begin(), depth_.end(), by_time);
    const fs::path dir(directory_);
    if (!rgb_.empty())
        write_file_atomically((dir / "rgb.txt").string(), file_list_text("color images", rgb_));
    write_file_atomically((dir / "depth.txt").string(), file_list_text("depth maps", depth_));
    if (!groundtruth.empty()) write_trajectory((dir / "groundtruth.txt").string(), groundtruth);
}

}  // namespace vscan
