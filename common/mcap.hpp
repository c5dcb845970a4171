// MCAP (https://mcap.dev/spec, major version 0) without DDS: a writer of chunked, indexed files and a
// reader that scans a file record by record, so that a file cut short (a process killed with kill -9)
// still yields every complete chunk. No MCAP library is packaged for Debian; this is the part of the
// specification the recorder needs: uncompressed chunks with CRC32, message indexes, a summary
// (schemas, channels, chunk/attachment/metadata indexes, statistics), summary offsets and footer.
// docs/RECORDING.md says how the run's files use it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace ncs::mcap {

// CRC-32 (ISO-HDLC, the zlib polynomial) that MCAP uses; crc is the value of the bytes before.
std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0);

enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kAttachment = 0x09,
  kAttachmentIndex = 0x0A,
  kStatistics = 0x0B,
  kMetadata = 0x0C,
  kMetadataIndex = 0x0D,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};
extern const char kMagic[8];

struct Schema {
  std::uint16_t id{0};
  std::string name, encoding, data;
};
struct Channel {
  std::uint16_t id{0}, schema_id{0};
  std::string topic, message_encoding;
  std::map<std::string, std::string> metadata;
};
struct Message {
  std::uint16_t channel_id{0};
  std::uint32_t sequence{0};
  std::uint64_t log_time{0}, publish_time{0};
  std::string_view data;  // into the buffer of the reader (or the caller's, to write)
};
struct Attachment {
  std::uint64_t log_time{0}, create_time{0};
  std::string name, media_type, data;
};
struct Metadata {
  std::string name;
  std::map<std::string, std::string> entries;
};

// Writes one MCAP file as the records arrive. Schemas and channels go to the data section (outside the
// chunks) when first used; messages into the open chunk; flush() closes the chunk, appends its message
// indexes and writes everything pending with write(2) (whole records, so a killed process leaves every
// record before its last flush intact). close() writes the data end, the summary and the footer.
// Not thread-safe: one writer thread.
class Writer {
 public:
  explicit Writer(const std::string& path, const std::string& profile = "");
  ~Writer();  // close(), errors swallowed
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  std::uint16_t add_schema(const std::string& name, const std::string& encoding, const std::string& data);
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata = {});
  void add_message(std::uint16_t channel_id, std::uint32_t sequence, std::uint64_t log_time, std::uint64_t publish_time,
                   const void* data, std::size_t size);
  void add_attachment(const Attachment& a);
  void add_metadata(const Metadata& m);
  // Closes the open chunk once it holds this many bytes of records.
  void set_chunk_size(std::size_t bytes) { chunk_size_ = bytes; }
  std::size_t chunk_bytes() const { return chunk_.size(); }
  void flush();
  void close();
  const std::string& path() const { return path_; }

 private:
  void close_chunk();
  void write_pending();
  std::string path_;
  int fd_{-1};
  bool closed_{false};
  std::uint64_t offset_{0};    // bytes written to the file so far
  std::uint32_t data_crc_{0};  // CRC of everything written so far (the data section, with the magic)
  std::string pending_;        // whole records not yet written
  std::size_t chunk_size_{1u << 20};
  std::string chunk_;  // records of the open chunk
  std::uint64_t chunk_start_{0}, chunk_end_{0};
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index_;  // (log_time, offset)
  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  std::string chunk_indexes_, attachment_indexes_, metadata_indexes_;  // summary records
  std::uint64_t message_count_{0}, start_{0}, end_{0};
  std::uint32_t chunk_count_{0}, attachment_count_{0}, metadata_count_{0};
  std::map<std::uint16_t, std::uint64_t> channel_counts_;
};

// What a scan of a file found: the records of the data section in file order (messages of every chunk
// whose CRC holds), and what stopped the scan early (empty when the file ends with a valid footer).
struct ScanResult {
  std::string bytes;  // the file; the messages' data point into it
  std::vector<Schema> schemas;
  std::vector<Channel> channels;
  std::vector<Message> messages;
  std::vector<Attachment> attachments;
  std::vector<Metadata> metadata;
  std::uint64_t chunks{0}, bad_chunks{0};  // chunks read, chunks refused (CRC mismatch, malformed)
  bool complete{false};                    // data end, summary and footer all there and the CRCs hold
  std::string problem;                     // why not complete (truncated, bad CRC, ...)
};
// Reads path (throws when it cannot be read or does not start with the MCAP magic).
ScanResult scan(const std::string& path);
ScanResult scan_bytes(std::string bytes);

// The run's single file: merges the fragments (each process's own MCAP file, complete or cut short) into
// out_path: one schema per (name, encoding, text), one channel per (topic, schema, encoding), the messages
// by log time (per channel in their order), chunks of ~1 MiB, then the attachments and metadata given.
// Written to out_path.tmp and renamed. Returns the number of messages.
struct MergeInput {
  std::vector<std::string> fragments;
  std::vector<Attachment> attachments;
  std::vector<Metadata> metadata;
};
std::uint64_t merge(const MergeInput& in, const std::string& out_path);

// The run folder's merge: <out>/run.mcap from the fragments <out>/mcap/*.mcap of this run (not older than
// <out>/scenario.resolved.yaml, which the launcher writes first) and an existing run.mcap of this run (a
// message in both is kept once), with the resolved scenario and summary.json as attachments and a metadata
// record "ncs" (fragments, their state). Fragments that were complete (closed by their process) are
// removed afterwards; one cut short stays, so a later merge (ncs summarize) still sees it. Returns a line
// for the log; empty when there was nothing to merge.
std::string merge_run(const std::string& out_dir);

}  // namespace ncs::mcap
