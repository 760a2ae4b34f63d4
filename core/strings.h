// Small string helpers shared by every layer: joining and splitting lists, reading whole ints, numbers written so
// that they read back exactly, the first line of a message, and Base64 (RFC 4648) for data embedded in text files.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace mvs2 {

// items joined by `sep`; with max_items > 0 and more items than that, the first max_items and
// "<sep>and N more".
std::string JoinStrings(const std::vector<std::string>& items, const std::string& sep, size_t max_items = 0);

// The pieces of `text` between the separators; empty text gives no pieces, a trailing separator no empty last
// piece ("a,b," gives {"a", "b"}, "a,,b" gives {"a", "", "b"}).
std::vector<std::string> SplitString(const std::string& text, char sep);

// `text` split into words as a POSIX shell splits a command line, without expansions: blanks separate words;
// 'single quotes' keep everything up to the next one; "double quotes" keep everything but a backslash before
// $ ` " \ or a newline; a backslash outside quotes keeps the next character (and drops a newline). '' and ""
// give an empty word. An unterminated quote or a trailing backslash throws mvs2::Error naming `what` (the
// option or file the text came from), e.g. SplitShellWords("--mem=8G --comment='a b'", "--slurm_args") gives
// {"--mem=8G", "--comment=a b"}.
std::vector<std::string> SplitShellWords(const std::string& text, const std::string& what);

// The int that is the whole of `text` (as std::stoi reads it: leading blanks and a sign allowed, nothing after
// it); nullopt for anything else (empty, trailing characters, out of range).
std::optional<int> ParseInt(const std::string& text);

// Two ints joined by `sep` ("3:7", "2/5"), each the whole of its side (ParseInt); nullopt otherwise.
std::optional<std::pair<int, int>> ParseIntPair(const std::string& text, char sep);

// 17 significant digits: the double reads back bit for bit (records, command lines of colmap).
std::string FormatExact(double value);

// Up to the first newline: colmap failures append their log's tail to the message, which stays in the log.
std::string FirstLine(const std::string& message);

// Standard Base64 with '=' padding.
std::string Base64(const std::string& bytes);

}  // namespace mvs2
