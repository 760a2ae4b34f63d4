#include "core/strings.h"

#include <cstdint>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "core/error.h"

namespace mvs2 {

std::string JoinStrings(const std::vector<std::string>& items, const std::string& sep, size_t max_items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) {
    if (max_items > 0 && i == max_items) {
      out += sep + "and " + std::to_string(items.size() - max_items) + " more";
      break;
    }
    if (i > 0) out += sep;
    out += items[i];
  }
  return out;
}

std::vector<std::string> SplitShellWords(const std::string& text, const std::string& what) {
  std::vector<std::string> words;
  std::string word;
  bool in_word = false;  // a word has begun, perhaps an empty quoted one
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == ' ' || c == '\t' || c == '\n') {
      if (in_word) words.push_back(word);
      word.clear();
      in_word = false;
    } else if (c == '\\') {
      MVS2_CHECK(i + 1 < text.size(), what << ": a backslash ends the text, with nothing to escape: " << text);
      if (text[++i] != '\n') {
        word += text[i];
        in_word = true;
      }
    } else if (c == '\'') {
      const size_t close = text.find('\'', i + 1);
      MVS2_CHECK(close != std::string::npos, what << ": unterminated single quote at character " << i + 1 << " of: "
                                                  << text);
      word += text.substr(i + 1, close - i - 1);
      in_word = true;
      i = close;
    } else if (c == '"') {
      size_t j = i + 1;
      for (; j < text.size() && text[j] != '"'; ++j) {
        if (text[j] == '\\' && j + 1 < text.size() && std::string("$`\"\\\n").find(text[j + 1]) != std::string::npos) {
          if (text[++j] != '\n') word += text[j];
        } else {
          word += text[j];
        }
      }
      MVS2_CHECK(j < text.size(), what << ": unterminated double quote at character " << i + 1 << " of: " << text);
      in_word = true;
      i = j;
    } else {
      word += c;
      in_word = true;
    }
  }
  if (in_word) words.push_back(word);
  return words;
}

std::vector<std::string> SplitString(const std::string& text, char sep) {
  std::vector<std::string> items;
  if (text.empty()) return items;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, sep)) items.push_back(item);
  return items;
}

std::optional<int> ParseInt(const std::string& text) {
  if (text.empty()) return std::nullopt;
  try {
    size_t used = 0;
    const int value = std::stoi(text, &used);
    if (used == text.size()) return value;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

std::optional<std::pair<int, int>> ParseIntPair(const std::string& text, char sep) {
  const size_t at = text.find(sep);
  if (at == std::string::npos) return std::nullopt;
  const std::optional<int> first = ParseInt(text.substr(0, at)), second = ParseInt(text.substr(at + 1));
  if (!first || !second) return std::nullopt;
  return std::make_pair(*first, *second);
}

std::string FormatExact(double value) {
  std::ostringstream out;
  out << std::setprecision(17) << value;
  return out.str();
}

std::string FirstLine(const std::string& message) { return message.substr(0, message.find('\n')); }

std::string Base64(const std::string& bytes) {
  static const char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t v = (uint8_t(bytes[i]) << 16) | (uint8_t(bytes[i + 1]) << 8) | uint8_t(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i + 1 == bytes.size()) {
    const uint32_t v = uint8_t(bytes[i]) << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == bytes.size()) {
    const uint32_t v = (uint8_t(bytes[i]) << 16) | (uint8_t(bytes[i + 1]) << 8);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

}  // namespace mvs2
