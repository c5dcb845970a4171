#include "common/mcap.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <tuple>

namespace ncs::mcap {

const char kMagic[8] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};

namespace {

// Slicing-by-8 tables of CRC-32 (ISO-HDLC, reflected 0xEDB88320): t[0] is the bytewise table,
// t[k][i] the CRC of byte i followed by k zero bytes, so eight bytes fold in one step.
using CrcTables = std::array<std::array<std::uint32_t, 256>, 8>;
CrcTables crc_tables() {
  CrcTables t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[0][i] = c;
  }
  for (std::uint32_t i = 0; i < 256; ++i)
    for (std::size_t k = 1; k < 8; ++k) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFF];
  return t;
}

// Little-endian primitives of the specification ("Serialization"): integers, strings and byte arrays
// with a uint32 length, maps with a uint32 byte length.
void u8(std::string& o, std::uint8_t v) { o += static_cast<char>(v); }
template <typename T>
void le(std::string& o, T v) {
  for (std::size_t i = 0; i < sizeof(T); ++i) o += static_cast<char>((static_cast<std::uint64_t>(v) >> (8 * i)) & 0xFF);
}
void str(std::string& o, std::string_view s) {
  le<std::uint32_t>(o, static_cast<std::uint32_t>(s.size()));
  o.append(s.data(), s.size());
}
void string_map(std::string& o, const std::map<std::string, std::string>& m) {
  std::string body;
  for (const auto& [k, v] : m) {
    str(body, k);
    str(body, v);
  }
  le<std::uint32_t>(o, static_cast<std::uint32_t>(body.size()));
  o += body;
}
// One record: opcode, uint64 content length, content.
void record(std::string& o, Op op, const std::string& content) {
  u8(o, op);
  le<std::uint64_t>(o, content.size());
  o += content;
}

std::string schema_content(const Schema& s) {
  std::string c;
  le<std::uint16_t>(c, s.id);
  str(c, s.name);
  str(c, s.encoding);
  str(c, s.data);  // uint32 length-prefixed bytes
  return c;
}
std::string channel_content(const Channel& ch) {
  std::string c;
  le<std::uint16_t>(c, ch.id);
  le<std::uint16_t>(c, ch.schema_id);
  str(c, ch.topic);
  str(c, ch.message_encoding);
  string_map(c, ch.metadata);
  return c;
}

void write_all(int fd, const char* p, std::size_t n, const std::string& path) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
}

// Reads the primitives back, bounded by the record: a field past its end throws (malformed record).
struct Cursor {
  const char* p;
  const char* end;
  void need(std::size_t n) const {
    if (static_cast<std::size_t>(end - p) < n) throw std::runtime_error("record shorter than its fields");
  }
  template <typename T>
  T le() {
    need(sizeof(T));
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i)
      v |= static_cast<std::uint64_t>(static_cast<unsigned char>(p[i])) << (8 * i);
    p += sizeof(T);
    return static_cast<T>(v);
  }
  std::string_view bytes(std::size_t n) {
    need(n);
    std::string_view s(p, n);
    p += n;
    return s;
  }
  std::string str() { return std::string(bytes(le<std::uint32_t>())); }
  std::map<std::string, std::string> string_map() {
    Cursor m{nullptr, nullptr};
    const auto n = le<std::uint32_t>();
    const auto body = bytes(n);
    m.p = body.data();
    m.end = body.data() + body.size();
    std::map<std::string, std::string> out;
    while (m.p < m.end) {
      std::string k = m.str();
      out[k] = m.str();
    }
    return out;
  }
};

}  // namespace

std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc) {
  static const CrcTables t = crc_tables();
  const auto* b = static_cast<const unsigned char*>(data);
  crc = ~crc;
  // Eight bytes at a time (the bytes' order within a word is explicit: any host endianness).
  for (; n >= 8; n -= 8, b += 8) {
    const std::uint32_t lo = crc ^ (static_cast<std::uint32_t>(b[0]) | static_cast<std::uint32_t>(b[1]) << 8 |
                                    static_cast<std::uint32_t>(b[2]) << 16 | static_cast<std::uint32_t>(b[3]) << 24);
    crc = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^ t[4][lo >> 24] ^ t[3][b[4]] ^
          t[2][b[5]] ^ t[1][b[6]] ^ t[0][b[7]];
  }
  for (; n > 0; --n, ++b) crc = t[0][(crc ^ *b) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

// ---------------------------------------------------------------- writer

Writer::Writer(const std::string& path, const std::string& profile) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  pending_.append(kMagic, sizeof kMagic);
  std::string h;
  str(h, profile);
  str(h, "ncs-emulator");
  record(pending_, kHeader, h);
  write_pending();
}

Writer::~Writer() {
  try {
    close();
  } catch (...) {
  }
  if (fd_ >= 0) ::close(fd_);
}

std::uint16_t Writer::add_schema(const std::string& name, const std::string& encoding, const std::string& data) {
  for (const auto& s : schemas_)
    if (s.name == name && s.encoding == encoding && s.data == data) return s.id;
  Schema s{static_cast<std::uint16_t>(schemas_.size() + 1), name, encoding, data};  // 0: no schema
  record(pending_, kSchema, schema_content(s));
  schemas_.push_back(std::move(s));
  return schemas_.back().id;
}

std::uint16_t Writer::add_channel(std::uint16_t schema_id, const std::string& topic,
                                  const std::string& message_encoding,
                                  const std::map<std::string, std::string>& metadata) {
  for (const auto& c : channels_)
    if (c.topic == topic && c.schema_id == schema_id && c.message_encoding == message_encoding) return c.id;
  if (channels_.size() >= 0xFFFF) throw std::runtime_error(path_ + ": too many channels");
  Channel c{static_cast<std::uint16_t>(channels_.size()), schema_id, topic, message_encoding, metadata};
  // Outside the chunks: a reader scanning a cut file meets it before any message of the channel.
  record(pending_, kChannel, channel_content(c));
  channels_.push_back(std::move(c));
  return channels_.back().id;
}

void Writer::add_message(std::uint16_t channel_id, std::uint32_t sequence, std::uint64_t log_time,
                         std::uint64_t publish_time, const void* data, std::size_t size) {
  if (closed_) throw std::runtime_error(path_ + ": message after close");
  if (chunk_.empty()) chunk_start_ = chunk_end_ = log_time;
  chunk_start_ = std::min(chunk_start_, log_time);
  chunk_end_ = std::max(chunk_end_, log_time);
  chunk_index_[channel_id].emplace_back(log_time, chunk_.size());
  u8(chunk_, kMessage);
  le<std::uint64_t>(chunk_, 2 + 4 + 8 + 8 + size);
  le<std::uint16_t>(chunk_, channel_id);
  le<std::uint32_t>(chunk_, sequence);
  le<std::uint64_t>(chunk_, log_time);
  le<std::uint64_t>(chunk_, publish_time);
  chunk_.append(static_cast<const char*>(data), size);
  if (message_count_ == 0 || log_time < start_) start_ = log_time;
  if (message_count_ == 0 || log_time > end_) end_ = log_time;
  ++message_count_;
  ++channel_counts_[channel_id];
  if (chunk_.size() >= chunk_size_) close_chunk();
}

void Writer::close_chunk() {
  if (chunk_.empty()) return;
  const std::uint64_t chunk_offset = offset_ + pending_.size();
  std::string c;
  le<std::uint64_t>(c, chunk_start_);
  le<std::uint64_t>(c, chunk_end_);
  le<std::uint64_t>(c, chunk_.size());                        // uncompressed size
  le<std::uint32_t>(c, crc32(chunk_.data(), chunk_.size()));  // uncompressed CRC
  str(c, "");                                                 // compression: none
  le<std::uint64_t>(c, chunk_.size());                        // records, uint64 length-prefixed
  c += chunk_;
  record(pending_, kChunk, c);
  const std::uint64_t chunk_length = offset_ + pending_.size() - chunk_offset;
  // The message indexes right after the chunk (offsets into its uncompressed records).
  std::map<std::uint16_t, std::uint64_t> index_offsets;
  const std::uint64_t indexes_start = offset_ + pending_.size();
  for (const auto& [channel, entries] : chunk_index_) {
    index_offsets[channel] = offset_ + pending_.size();
    std::string m;
    le<std::uint16_t>(m, channel);
    le<std::uint32_t>(m, static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& [t, off] : entries) {
      le<std::uint64_t>(m, t);
      le<std::uint64_t>(m, off);
    }
    record(pending_, kMessageIndex, m);
  }
  const std::uint64_t indexes_length = offset_ + pending_.size() - indexes_start;
  std::string ci;
  le<std::uint64_t>(ci, chunk_start_);
  le<std::uint64_t>(ci, chunk_end_);
  le<std::uint64_t>(ci, chunk_offset);
  le<std::uint64_t>(ci, chunk_length);
  le<std::uint32_t>(ci, static_cast<std::uint32_t>(index_offsets.size() * 10));
  for (const auto& [channel, off] : index_offsets) {
    le<std::uint16_t>(ci, channel);
    le<std::uint64_t>(ci, off);
  }
  le<std::uint64_t>(ci, indexes_length);
  str(ci, "");
  le<std::uint64_t>(ci, chunk_.size());  // compressed size = uncompressed (none)
  le<std::uint64_t>(ci, chunk_.size());
  record(chunk_indexes_, kChunkIndex, ci);
  ++chunk_count_;
  chunk_.clear();
  chunk_index_.clear();
  if (chunk_.capacity() > 2 * chunk_size_ + (1u << 16)) chunk_.shrink_to_fit();
}

void Writer::add_attachment(const Attachment& a) {
  close_chunk();  // attachments live outside the chunks
  const std::uint64_t at = offset_ + pending_.size();
  std::string c;
  le<std::uint64_t>(c, a.log_time);
  le<std::uint64_t>(c, a.create_time);
  str(c, a.name);
  str(c, a.media_type);
  le<std::uint64_t>(c, a.data.size());
  c += a.data;
  le<std::uint32_t>(c, crc32(c.data(), c.size()));  // CRC of the fields before it
  record(pending_, kAttachment, c);
  std::string ai;
  le<std::uint64_t>(ai, at);
  le<std::uint64_t>(ai, offset_ + pending_.size() - at);
  le<std::uint64_t>(ai, a.log_time);
  le<std::uint64_t>(ai, a.create_time);
  le<std::uint64_t>(ai, a.data.size());
  str(ai, a.name);
  str(ai, a.media_type);
  record(attachment_indexes_, kAttachmentIndex, ai);
  ++attachment_count_;
}

void Writer::add_metadata(const Metadata& m) {
  close_chunk();
  const std::uint64_t at = offset_ + pending_.size();
  std::string c;
  str(c, m.name);
  string_map(c, m.entries);
  record(pending_, kMetadata, c);
  std::string mi;
  le<std::uint64_t>(mi, at);
  le<std::uint64_t>(mi, offset_ + pending_.size() - at);
  str(mi, m.name);
  record(metadata_indexes_, kMetadataIndex, mi);
  ++metadata_count_;
}

void Writer::write_pending() {
  if (pending_.empty()) return;
  write_all(fd_, pending_.data(), pending_.size(), path_);
  data_crc_ = crc32(pending_.data(), pending_.size(), data_crc_);
  offset_ += pending_.size();
  pending_.clear();
  if (pending_.capacity() > (1u << 22)) pending_.shrink_to_fit();
}

void Writer::flush() {
  if (closed_) return;
  close_chunk();
  write_pending();
}

void Writer::close() {
  if (closed_ || fd_ < 0) return;
  flush();
  closed_ = true;
  // Data end: the CRC of the file up to here, magic included.
  std::string de;
  le<std::uint32_t>(de, data_crc_);
  std::string tail;
  record(tail, kDataEnd, de);
  const std::uint64_t summary_start = offset_ + tail.size();
  std::string summary;
  // The summary groups, each remembered for its summary offset record.
  std::vector<std::tuple<Op, std::uint64_t, std::uint64_t>> groups;
  const auto group = [&](Op op, const std::string& records) {
    if (records.empty()) return;
    groups.emplace_back(op, summary_start + summary.size(), records.size());
    summary += records;
  };
  std::string s;
  for (const auto& sc : schemas_) record(s, kSchema, schema_content(sc));
  group(kSchema, s);
  std::string ch;
  for (const auto& c : channels_) record(ch, kChannel, channel_content(c));
  group(kChannel, ch);
  std::string st;
  le<std::uint64_t>(st, message_count_);
  le<std::uint16_t>(st, static_cast<std::uint16_t>(schemas_.size()));
  le<std::uint32_t>(st, static_cast<std::uint32_t>(channels_.size()));
  le<std::uint32_t>(st, attachment_count_);
  le<std::uint32_t>(st, metadata_count_);
  le<std::uint32_t>(st, chunk_count_);
  le<std::uint64_t>(st, start_);
  le<std::uint64_t>(st, end_);
  le<std::uint32_t>(st, static_cast<std::uint32_t>(channel_counts_.size() * 10));
  for (const auto& [c, n] : channel_counts_) {
    le<std::uint16_t>(st, c);
    le<std::uint64_t>(st, n);
  }
  std::string stats;
  record(stats, kStatistics, st);
  group(kStatistics, stats);
  group(kChunkIndex, chunk_indexes_);
  group(kAttachmentIndex, attachment_indexes_);
  group(kMetadataIndex, metadata_indexes_);
  const std::uint64_t offsets_start = summary_start + summary.size();
  for (const auto& [op, start, length] : groups) {
    std::string so;
    u8(so, op);
    le<std::uint64_t>(so, start);
    le<std::uint64_t>(so, length);
    record(summary, kSummaryOffset, so);
  }
  // Footer: its CRC covers the summary, the summary offsets and the footer's fields before it.
  std::string footer;
  u8(footer, kFooter);
  le<std::uint64_t>(footer, 8 + 8 + 4);
  le<std::uint64_t>(footer, summary.empty() ? 0 : summary_start);
  le<std::uint64_t>(footer, groups.empty() ? 0 : offsets_start);
  std::uint32_t crc = crc32(summary.data(), summary.size());
  crc = crc32(footer.data(), footer.size(), crc);
  le<std::uint32_t>(footer, crc);
  pending_ = tail + summary + footer + std::string(kMagic, sizeof kMagic);
  write_pending();
  ::close(fd_);
  fd_ = -1;
}

// ---------------------------------------------------------------- reader

ScanResult scan(const std::string& path) {
  // One allocation of the file's size (a run's file can be large; no second copy through a stream buffer).
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw std::runtime_error("cannot read " + path);
  std::string bytes(static_cast<std::size_t>(f.tellg()), '\0');
  f.seekg(0);
  if (!f.read(bytes.data(), static_cast<std::streamsize>(bytes.size())))
    throw std::runtime_error("cannot read " + path);
  try {
    return scan_bytes(std::move(bytes));
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

namespace {
// The records of a section or of a chunk's records, in order; on_record(op, content) for each.
// Returns the offset past the last complete record (a record cut short stops the walk).
template <typename F>
std::size_t walk(std::string_view b, std::size_t at, F&& on_record) {
  while (at + 9 <= b.size()) {
    const auto op = static_cast<std::uint8_t>(b[at]);
    Cursor c{b.data() + at + 1, b.data() + b.size()};
    const auto len = c.le<std::uint64_t>();
    if (len > b.size() - at - 9) break;
    if (!on_record(op, std::string_view(b.data() + at + 9, len), at)) return at;
    at += 9 + len;
  }
  return at;
}
}  // namespace

namespace {
// A schema, channel or message record (of the data section or of a chunk) into r.
void scan_record(ScanResult& r, std::uint8_t op, std::string_view content) {
  Cursor c{content.data(), content.data() + content.size()};
  if (op == kSchema) {
    Schema s;
    s.id = c.le<std::uint16_t>();
    s.name = c.str();
    s.encoding = c.str();
    s.data = c.str();
    r.schemas.push_back(std::move(s));
  } else if (op == kChannel) {
    Channel ch;
    ch.id = c.le<std::uint16_t>();
    ch.schema_id = c.le<std::uint16_t>();
    ch.topic = c.str();
    ch.message_encoding = c.str();
    ch.metadata = c.string_map();
    r.channels.push_back(std::move(ch));
  } else if (op == kMessage) {
    Message m;
    m.channel_id = c.le<std::uint16_t>();
    m.sequence = c.le<std::uint32_t>();
    m.log_time = c.le<std::uint64_t>();
    m.publish_time = c.le<std::uint64_t>();
    m.data = std::string_view(c.p, static_cast<std::size_t>(c.end - c.p));
    r.messages.push_back(m);
  }
}

// A chunk at byte `at`: its records into r, or counted bad (compressed, CRC, cut short: none of
// its messages is kept).
void scan_chunk(ScanResult& r, std::string_view content, std::size_t at) {
  Cursor c{content.data(), content.data() + content.size()};
  c.le<std::uint64_t>();
  c.le<std::uint64_t>();
  const auto size = c.le<std::uint64_t>();
  const auto crc = c.le<std::uint32_t>();
  const auto compression = c.str();
  const auto records = c.bytes(c.le<std::uint64_t>());
  if (!compression.empty() || records.size() != size || (crc != 0 && crc32(records.data(), records.size()) != crc)) {
    ++r.bad_chunks;  // compressed (not written by us) or damaged: its messages are not trusted
    if (r.problem.empty())
      r.problem = compression.empty() ? "chunk at byte " + std::to_string(at) + ": CRC mismatch" : "compressed chunk";
    return;
  }
  const auto n_messages = r.messages.size();
  try {
    const auto stop = walk(records, 0, [&](std::uint8_t iop, std::string_view ic, std::size_t) {
      scan_record(r, iop, ic);
      return true;
    });
    if (stop != records.size()) throw std::runtime_error("records cut short");
  } catch (const std::exception& e) {
    r.messages.resize(n_messages);
    ++r.bad_chunks;
    if (r.problem.empty()) r.problem = "chunk at byte " + std::to_string(at) + ": " + e.what();
    return;
  }
  ++r.chunks;
}

void scan_attachment(ScanResult& r, std::string_view content) {
  Cursor c{content.data(), content.data() + content.size()};
  Attachment a;
  a.log_time = c.le<std::uint64_t>();
  a.create_time = c.le<std::uint64_t>();
  a.name = c.str();
  a.media_type = c.str();
  a.data = std::string(c.bytes(c.le<std::uint64_t>()));
  const auto fields = static_cast<std::size_t>(c.p - content.data());
  const auto crc = c.le<std::uint32_t>();
  if (crc != 0 && crc != crc32(content.data(), fields)) {
    if (r.problem.empty()) r.problem = "attachment " + a.name + ": CRC mismatch";
    return;
  }
  r.attachments.push_back(std::move(a));
}

// The data section's end, the footer and the summary's CRC; the first problem into r.problem.
void check_end(ScanResult& r, std::string_view b, std::uint32_t data_crc, std::size_t data_end_at) {
  if (data_crc != 0 && crc32(b.data(), data_end_at) != data_crc) {
    if (r.problem.empty()) r.problem = "data section CRC mismatch";
    return;
  }
  // The footer: the last record before the closing magic.
  const std::size_t footer_at = b.size() >= 8 + 29 ? b.size() - 8 - 29 : 0;
  if (footer_at == 0 || b.compare(b.size() - 8, 8, std::string_view(kMagic, 8)) != 0 ||
      static_cast<std::uint8_t>(b[footer_at]) != kFooter) {
    if (r.problem.empty()) r.problem = "no footer";
    return;
  }
  Cursor f{b.data() + footer_at + 9, b.data() + b.size() - 8};
  const auto summary_start = f.le<std::uint64_t>();
  f.le<std::uint64_t>();
  const auto crc = f.le<std::uint32_t>();
  const std::size_t from = summary_start ? summary_start : footer_at;
  if (from > footer_at || (crc != 0 && crc32(b.data() + from, footer_at + 9 + 16 - from) != crc)) {
    if (r.problem.empty()) r.problem = "summary CRC mismatch";
    return;
  }
  r.complete = r.problem.empty();
}
}  // namespace

ScanResult scan_bytes(std::string bytes) {
  ScanResult r;
  r.bytes = std::move(bytes);
  const std::string_view b(r.bytes);
  if (b.size() < 8 || b.compare(0, 8, std::string_view(kMagic, 8)) != 0) throw std::runtime_error("not an MCAP file");
  bool data_end = false;
  std::uint32_t data_crc = 0;
  std::size_t data_end_at = 0;
  std::size_t end = 8;
  try {
    end = walk(b, 8, [&](std::uint8_t op, std::string_view content, std::size_t at) {
      if (op == kChunk) {
        scan_chunk(r, content, at);
      } else if (op == kAttachment) {
        scan_attachment(r, content);
      } else if (op == kMetadata) {
        Cursor c{content.data(), content.data() + content.size()};
        Metadata m;
        m.name = c.str();
        m.entries = c.string_map();
        r.metadata.push_back(std::move(m));
      } else if (op == kDataEnd) {
        Cursor c{content.data(), content.data() + content.size()};
        data_crc = c.le<std::uint32_t>();
        data_end = true;
        data_end_at = at;
        return false;
      } else {
        scan_record(r, op, content);
      }
      return true;
    });
  } catch (const std::exception& e) {
    if (r.problem.empty()) r.problem = std::string("malformed record: ") + e.what();
    return r;
  }
  if (!data_end) {
    if (r.problem.empty())
      r.problem = "no data end record (the file was cut short at byte " + std::to_string(end) + ")";
    return r;
  }
  check_end(r, b, data_crc, data_end_at);
  return r;
}

// ---------------------------------------------------------------- merge

std::uint64_t merge(const MergeInput& in, const std::string& out_path) {
  std::vector<ScanResult> scans;
  scans.reserve(in.fragments.size());
  for (const auto& p : in.fragments) scans.push_back(scan(p));
  const std::string tmp = out_path + ".tmp";
  std::uint64_t n = 0;
  {
    Writer w(tmp);
    struct Ref {
      std::uint64_t log_time;
      std::size_t scan, index;
      std::uint16_t channel;
    };
    std::vector<Ref> refs;
    for (std::size_t i = 0; i < scans.size(); ++i) {
      const auto& s = scans[i];
      std::map<std::uint16_t, std::uint16_t> schema_ids, channel_ids;
      for (const auto& sc : s.schemas) schema_ids[sc.id] = w.add_schema(sc.name, sc.encoding, sc.data);
      for (const auto& ch : s.channels) {
        const auto it = schema_ids.find(ch.schema_id);
        channel_ids[ch.id] =
            w.add_channel(it == schema_ids.end() ? 0 : it->second, ch.topic, ch.message_encoding, ch.metadata);
      }
      for (std::size_t j = 0; j < s.messages.size(); ++j) {
        const auto it = channel_ids.find(s.messages[j].channel_id);
        if (it == channel_ids.end()) continue;  // a message of no known channel: not readable, left out
        refs.push_back({s.messages[j].log_time, i, j, it->second});
      }
    }
    // By log time; within one time by channel and sequence, so that a message in two inputs (a fragment
    // and the run.mcap it was merged into before) sits next to its copy and is written once.
    const auto msg = [&](const Ref& r) -> const Message& { return scans[r.scan].messages[r.index]; };
    std::stable_sort(refs.begin(), refs.end(), [&](const Ref& a, const Ref& b) {
      return std::tie(a.log_time, a.channel, msg(a).sequence) < std::tie(b.log_time, b.channel, msg(b).sequence);
    });
    for (std::size_t i = 0; i < refs.size(); ++i) {
      const Message& m = msg(refs[i]);
      bool dup = false;
      for (std::size_t j = i; j-- > 0 && refs[j].log_time == refs[i].log_time && !dup;) {
        const Message& o = msg(refs[j]);
        dup = refs[j].channel == refs[i].channel && o.sequence == m.sequence && o.publish_time == m.publish_time &&
              o.data == m.data;
      }
      if (dup) continue;
      w.add_message(refs[i].channel, m.sequence, m.log_time, m.publish_time, m.data.data(), m.data.size());
      ++n;
    }
    for (const auto& a : in.attachments) w.add_attachment(a);
    for (const auto& m : in.metadata) w.add_metadata(m);
    w.close();
  }
  if (std::rename(tmp.c_str(), out_path.c_str()) != 0)
    throw std::runtime_error("cannot rename " + tmp + " to " + out_path + ": " + std::strerror(errno));
  return n;
}

std::string merge_run(const std::string& out_dir) {
  namespace fs = std::filesystem;
  const fs::path out(out_dir), run = out / "run.mcap", resolved = out / "scenario.resolved.yaml";
  std::error_code ec;
  const auto since = fs::exists(resolved) ? fs::last_write_time(resolved) : fs::file_time_type::min();
  const auto fresh = [&](const fs::path& p) { return fs::last_write_time(p, ec) >= since && !ec; };
  std::vector<std::string> fragments;
  if (fs::is_directory(out / "mcap"))
    for (const auto& e : fs::directory_iterator(out / "mcap"))
      if (e.is_regular_file() && e.path().extension() == ".mcap" && fresh(e.path()))
        fragments.push_back(e.path().string());
  std::sort(fragments.begin(), fragments.end());
  // Nothing new: run.mcap of this run is rewritten only to attach the summary of now (ncs summarize).
  if (fragments.empty() && !(fs::exists(run) && fresh(run))) return {};
  MergeInput in;
  std::string states;
  std::vector<std::string> complete;
  for (const auto& f : fragments) {
    const ScanResult s = scan(f);  // a fragment that is no MCAP file at all: an error of the run
    states += fs::path(f).filename().string() + ": " + std::to_string(s.messages.size()) + " messages, " +
              (s.complete ? std::string("complete") : s.problem) + "\n";
    if (s.complete) complete.push_back(f);
    in.fragments.push_back(f);
  }
  if (fs::exists(run) && fresh(run)) in.fragments.push_back(run.string());
  const auto read = [](const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::ostringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  const auto now = static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count());
  if (fs::exists(resolved))
    in.attachments.push_back({0, now, "scenario.resolved.yaml", "application/yaml", read(resolved)});
  if (fs::exists(out / "summary.json"))
    in.attachments.push_back({0, now, "summary.json", "application/json", read(out / "summary.json")});
  in.metadata.push_back({"ncs", {{"fragments", states}, {"writer", "ncs-emulator (docs/RECORDING.md)"}}});
  const std::uint64_t n = merge(in, run.string());
  for (const auto& f : complete) fs::remove(f, ec);
  if (fs::is_directory(out / "mcap") && fs::is_empty(out / "mcap", ec)) fs::remove(out / "mcap", ec);
  return run.string() + ": " + std::to_string(n) + " messages from " + std::to_string(fragments.size()) +
         " fragments (" + std::to_string(complete.size()) + " complete)";
}

}  // namespace ncs::mcap
