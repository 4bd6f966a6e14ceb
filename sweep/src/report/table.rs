//! One table, two renderings: a [`Table`] of typed [`Value`]s writes itself as CSV (every digit,
//! one field per number) and as a Markdown table (rounded, a mean and its std in one cell), so a
//! report's CSV and Markdown cannot disagree about what a row holds.

use std::fmt::Write as _;

use crate::stats::Interval;

/// One column: its Markdown heading (`None`: CSV only), its CSV headings (one per field its
/// values write; none: Markdown only), and whether Markdown aligns it right (numbers).
pub(super) struct Column {
    md: Option<String>,
    csv: Vec<String>,
    right: bool,
}

impl Column {
    /// A text column in both renderings, one CSV field.
    pub(super) fn text(md: &str, csv: &str) -> Column {
        Column {
            md: Some(md.into()),
            csv: vec![csv.into()],
            right: false,
        }
    }

    /// A number column in both renderings, with one CSV field per entry of `csv`.
    pub(super) fn number(md: &str, csv: &[&str]) -> Column {
        Column {
            md: Some(md.into()),
            csv: csv.iter().map(|&c| c.into()).collect(),
            right: true,
        }
    }

    /// A column of the CSV only.
    pub(super) fn csv_only(csv: &str) -> Column {
        Column {
            md: None,
            csv: vec![csv.into()],
            right: false,
        }
    }

    /// A column of the Markdown only.
    pub(super) fn md_only(md: &str, right: bool) -> Column {
        Column {
            md: Some(md.into()),
            csv: vec![],
            right,
        }
    }
}

/// A table cell's value.
#[derive(Debug, Clone)]
pub(super) enum Value {
    /// Free text: quoted in CSV where it needs it, escaped in Markdown.
    Text(String),
    /// An identifier: as it is in CSV, in backticks in Markdown.
    Code(String),
    /// A count or a step.
    Int(u64),
    /// A number: every digit in CSV, `.1` (the second field's decimals) in Markdown.
    Num(f64, usize),
    /// Mean and std: two CSV fields, `m ± s` with the decimals given in Markdown.
    MeanStd(f64, f64, usize),
    /// An interquartile mean with its bootstrap interval where one was drawn: three CSV fields
    /// (point, low, high), `p [lo, hi]` in Markdown.
    Iqm(Option<Interval>, Option<f64>),
    /// Nothing recorded: empty in both.
    Blank,
    /// Not available: empty in CSV, `n/a` in Markdown.
    NotAvailable,
}

impl Value {
    fn csv(&self, fields: usize, out: &mut Vec<String>) {
        match self {
            Value::Text(s) => out.push(csv_field(s)),
            Value::Code(s) => out.push(s.clone()),
            Value::Int(n) => out.push(n.to_string()),
            Value::Num(x, _) => out.push(x.to_string()),
            Value::MeanStd(m, s, _) => out.extend([m.to_string(), s.to_string()]),
            Value::Iqm(Some(i), _) => {
                out.extend([i.point.to_string(), i.lo.to_string(), i.hi.to_string()])
            }
            Value::Iqm(None, point) => out.extend([
                point.map_or(String::new(), |p| p.to_string()),
                String::new(),
                String::new(),
            ]),
            Value::Blank | Value::NotAvailable => out.extend((0..fields).map(|_| String::new())),
        }
    }

    fn markdown(&self) -> String {
        match self {
            Value::Text(s) => md_cell(s),
            Value::Code(s) => format!("`{s}`"),
            Value::Int(n) => n.to_string(),
            Value::Num(x, d) => format!("{x:.d$}"),
            Value::MeanStd(m, s, d) => format!("{m:.d$} ± {s:.d$}"),
            Value::Iqm(Some(i), _) => format!("{:.1} [{:.1}, {:.1}]", i.point, i.lo, i.hi),
            Value::Iqm(None, Some(p)) => format!("{p:.1}"),
            Value::Iqm(None, None) | Value::NotAvailable => "n/a".into(),
            Value::Blank => String::new(),
        }
    }
}

/// Rows of [`Value`]s under [`Column`]s.
pub(super) struct Table {
    columns: Vec<Column>,
    rows: Vec<Vec<Value>>,
}

impl Table {
    pub(super) fn new(columns: Vec<Column>) -> Table {
        Table {
            columns,
            rows: vec![],
        }
    }

    /// Adds a row, one value per column.
    pub(super) fn push(&mut self, row: Vec<Value>) {
        debug_assert_eq!(row.len(), self.columns.len(), "one value per column");
        self.rows.push(row);
    }

    /// The header line and a line per row.
    pub(super) fn csv(&self) -> String {
        let csv_columns = || self.columns.iter().filter(|c| !c.csv.is_empty());
        let mut out = csv_columns()
            .flat_map(|c| c.csv.iter().map(String::as_str))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for row in &self.rows {
            let mut fields = vec![];
            for (c, v) in self.columns.iter().zip(row) {
                if !c.csv.is_empty() {
                    v.csv(c.csv.len(), &mut fields);
                }
            }
            out.push_str(&fields.join(","));
            out.push('\n');
        }
        out
    }

    /// A Markdown table: the header, its alignment row and a line per row.
    pub(super) fn markdown(&self) -> String {
        let md_columns: Vec<(usize, &Column)> = self
            .columns
            .iter()
            .enumerate()
            .filter(|(_, c)| c.md.is_some())
            .collect();
        let mut out = String::from("|");
        for (_, c) in &md_columns {
            let _ = write!(out, " {} |", c.md.as_deref().unwrap_or_default());
        }
        out.push_str("\n|");
        for (_, c) in &md_columns {
            out.push_str(if c.right { "---:|" } else { "---|" });
        }
        out.push('\n');
        for row in &self.rows {
            out.push('|');
            for &(i, _) in &md_columns {
                let _ = write!(out, " {} |", row[i].markdown());
            }
            out.push('\n');
        }
        out
    }
}

/// A CSV field, quoted where it holds a comma, quote or line break (RFC 4180).
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Text for a Markdown table cell: a `|` or a line break would end the cell or the row.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\r', '\n'], " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_quoted_only_where_needed() {
        assert_eq!(csv_field("base"), "base");
        assert_eq!(csv_field("a=1, b=\"x\""), "\"a=1, b=\"\"x\"\"\"");
        assert_eq!(md_cell("a|b\nc"), "a\\|b c");
    }

    #[test]
    fn one_table_renders_the_same_row_to_csv_and_markdown() {
        let mut t = Table::new(vec![
            Column::text("group", "group"),
            Column::csv_only("seed"),
            Column::number("score (mean ± std)", &["score_mean", "score_std"]),
            Column::number("IQM", &["iqm", "lo", "hi"]),
            Column::md_only("note", false),
        ]);
        t.push(vec![
            Value::Text("a, b".into()),
            Value::Int(3),
            Value::MeanStd(1.25, 0.5, 1),
            Value::Iqm(None, Some(2.0)),
            Value::NotAvailable,
        ]);
        t.push(vec![
            Value::Text("c|d".into()),
            Value::Int(4),
            Value::NotAvailable,
            Value::Iqm(
                Some(Interval {
                    point: 2.0,
                    lo: 1.0,
                    hi: 3.0,
                }),
                None,
            ),
            Value::Code("x".into()),
        ]);
        assert_eq!(
            t.csv(),
            "group,seed,score_mean,score_std,iqm,lo,hi\n\"a, b\",3,1.25,0.5,2,,\nc|d,4,,,2,1,3\n"
        );
        assert_eq!(
            t.markdown(),
            "| group | score (mean ± std) | IQM | note |\n|---|---:|---:|---|\n\
             | a, b | 1.2 ± 0.5 | 2.0 | n/a |\n| c\\|d | n/a | 2.0 [1.0, 3.0] | `x` |\n"
        );
    }
}
