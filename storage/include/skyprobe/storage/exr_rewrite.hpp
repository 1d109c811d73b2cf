// Replacing an archived probe's EXR by one with the same pixels and a new header (the products'
// backfill), so that a crash or a failure at any step leaves either the old file or the new one,
// and the catalog's size and checksum of whichever is in place.
//
// The steps: the new file is written beside the old one under a temporary name (kTempMarker) and
// read back (pixels bit-identical, header as given); a journal (DATA_DIR/exr_rewrite.journal,
// written durably) names the probe and both checksums; the new file is renamed over the old one;
// the catalog takes the new size and checksum; the journal is removed. resolve_exr_rewrite_journal
// finishes or forgets an interrupted rewrite by the checksum of the file in place: the new one's
// gets its catalog figures, the old one's is left as it is. The archive's recovery runs it first.
#pragma once

#include <filesystem>
#include <string>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/storage/catalog.hpp"
#include "skyprobe/storage/io.hpp"

namespace skyprobe {

inline constexpr const char* kExrRewriteJournalFileName = "exr_rewrite.journal";

// Replaces `row`'s EXR by `probe`, which must carry the file's pixels as read_probe_exr gave them;
// returns the row with the new size and checksum. Refused (StorageError, nothing changed) when the
// file in place does not have the catalog's checksum, or the file written reads back with other
// pixels or another header. A failure after the journal is written is resolved before this throws;
// a journal an earlier call left (killed, or the catalog refused its update) is resolved first. The
// caller holds the archive's lock (ArchiveLock).
ProbeRow rewrite_probe_exr(Catalog& catalog, const std::filesystem::path& data_dir, const ProbeRow& row,
                           const Probe& probe, StorageIo& io);

enum class RewriteResolution {
    none,         // no journal: no rewrite was interrupted
    completed,    // the new file was in place: the catalog has its size and checksum now
    rolled_back,  // the old file was in place: the new one (if written) is removed
    unresolved,   // neither checksum matches (or the journal is unreadable): logged, journal removed
};
const char* to_string(RewriteResolution r);  // "none", "completed", "rolled_back", "unresolved"

// Never leaves the journal behind except when the catalog refuses the update (a StorageError then
// propagates and the next call tries again).
RewriteResolution resolve_exr_rewrite_journal(Catalog& catalog, const std::filesystem::path& data_dir, StorageIo& io);

}  // namespace skyprobe
