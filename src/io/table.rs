//! CSV tables as users bring them: RFC 4180 through the `csv` crate (quoted fields, commas and line
//! breaks inside quotes, doubled quotes, CRLF line ends, a UTF-8 byte-order mark before the header, as
//! spreadsheets export them), cells trimmed, blank lines skipped. Errors name the line and say how to
//! fix the file; the caller adds the file's name.

/// A header and rows of text cells, each row as long as the header.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Row>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Line of the file the row starts on, from 1.
    pub line: u64,
    pub cells: Vec<String>,
}

impl Table {
    /// The index of the column named `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|c| c == name)
    }

    /// The header as the file spells it, for messages.
    pub fn header_line(&self) -> String {
        self.header.join(",")
    }
}

/// Parses `bytes` as a CSV table with a header line.
pub fn parse(bytes: &[u8]) -> Result<Table, String> {
    if bytes.starts_with(&[0xff, 0xfe]) || bytes.starts_with(&[0xfe, 0xff]) {
        return Err("the file is UTF-16 text; save it as CSV in UTF-8 (in a spreadsheet: \"CSV UTF-8\")".into());
    }
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(bytes);
    let mut records = reader.records();
    // From the record's byte offset: the csv crate's own line count is one short after a CRLF line end,
    // where a record's start is reported at the line feed.
    let line_at = |p: &csv::Position| {
        let mut at = (p.byte() as usize).min(bytes.len());
        while matches!(bytes.get(at), Some(b'\r' | b'\n')) {
            at += 1;
        }
        1 + bytes[..at].iter().filter(|&&b| b == b'\n').count() as u64
    };
    let line_of = |r: &csv::StringRecord| r.position().map_or(0, line_at);
    let bad = |e: csv::Error| match e.position() {
        Some(p) => format!("line {}: {e}", line_at(p)),
        None => e.to_string(),
    };
    let header = match records.next() {
        None => return Err("the file is empty: it needs a header line naming the columns".into()),
        Some(r) => r.map_err(bad)?,
    };
    let header: Vec<String> = header.iter().map(str::to_string).collect();
    if header.len() == 1 && header[0].contains(';') {
        return Err(format!(
            "the header `{}` is one column with semicolons in it: separate the columns with commas (export as CSV with \
             the comma as delimiter)",
            header[0]
        ));
    }
    let mut rows = Vec::new();
    for r in records {
        let r = r.map_err(bad)?;
        // A spreadsheet's empty row is a line of delimiters only.
        if r.iter().all(str::is_empty) {
            continue;
        }
        if r.len() != header.len() {
            return Err(format!("line {}: {} fields, the header has {}", line_of(&r), r.len(), header.len()));
        }
        rows.push(Row { line: line_of(&r), cells: r.iter().map(str::to_string).collect() });
    }
    Ok(Table { header, rows })
}
