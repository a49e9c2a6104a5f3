#pragma once
// Manual pages and --help text from one table. A program describes its usage once (synopsis,
// paragraphs, tagged entries such as options) and prints it either as plain text for --help
// or as a roff man page (the man(7) macros) for `--print-man-page`, so the installed manual
// cannot drift from the program. Roff is written by hand here: no pandoc or help2man at
// build time.
#include <string>
#include <string_view>
#include <vector>

namespace shimmercal::formats {

// One block of a section: a filled paragraph, a tagged entry (an option and what it does), or
// an example kept as written (no filling).
struct ManBlock {
  enum class Kind { Paragraph, Entry, Example };
  Kind kind = Kind::Paragraph;
  std::string tag;   // Entry only: "--sensor S" (words starting with '-' bold, the others italic)
  std::string text;  // plain text; Example: lines separated by '\n'

  static ManBlock paragraph(std::string text) { return {Kind::Paragraph, {}, std::move(text)}; }
  static ManBlock entry(std::string tag, std::string text) { return {Kind::Entry, std::move(tag), std::move(text)}; }
  static ManBlock example(std::string text) { return {Kind::Example, {}, std::move(text)}; }
};

struct ManSection {
  std::string title;  // upper case by convention: "OPTIONS"
  std::vector<ManBlock> blocks;
};

struct ManPage {
  std::string name;     // "shimmercald"
  int section = 1;      // 1 commands, 8 system administration
  std::string summary;  // the NAME line after the dash
  std::string source;   // "shimmercal 0.1.0"
  std::string manual;   // "shimmercal manual"
  std::vector<std::string> synopsis;  // lines; the first word is the program (bold)
  std::vector<ManSection> sections;   // after NAME and SYNOPSIS
};

// The page in roff (man macros). Text is escaped: backslashes, a leading '.' or '\'', and the
// hyphens of options (so `--listen` is typed as minus signs when copied from the page).
std::string to_roff(const ManPage& page);

// Plain-text help: `text` filled to `width` columns, every line indented by `indent`.
std::string fill_text(std::string_view text, std::size_t indent, std::size_t width = 92);
// Tagged entries as --help prints them: the tag, then the text filled in a column starting
// at `indent + tag_width` (on the next line when the tag is longer).
std::string format_entries(const std::vector<ManBlock>& entries, std::size_t indent, std::size_t tag_width,
                           std::size_t width = 92);

}  // namespace shimmercal::formats
