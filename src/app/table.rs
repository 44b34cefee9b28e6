//! The one writer of the Markdown tables the workbench prints and files (`results`,
//! `comparison.md`): a header, then rows of cells, each row `| a | b | … |`.

/// A Markdown table being built.
#[derive(Debug, Clone, Default)]
pub struct Markdown {
    columns: usize,
    text: String,
}

impl Markdown {
    /// A table with these column headers.
    pub fn new<S: AsRef<str>>(header: &[S]) -> Self {
        let mut t = Markdown {
            columns: header.len(),
            text: String::new(),
        };
        t.line(header.iter().map(|h| h.as_ref().to_string()));
        t.line((0..header.len()).map(|_| "---".to_string()));
        t
    }

    fn line(&mut self, cells: impl Iterator<Item = String>) {
        let cells: Vec<String> = cells.collect();
        self.text.push_str(&format!("| {} |\n", cells.join(" | ")));
    }

    /// Appends a row; missing trailing cells are left empty.
    pub fn row(&mut self, mut cells: Vec<String>) {
        debug_assert!(cells.len() <= self.columns, "{cells:?}");
        cells.resize(self.columns, String::new());
        self.line(cells.into_iter());
    }

    /// The table's text.
    pub fn render(self) -> String {
        self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_the_header() {
        let mut t = Markdown::new(&["a", "b", "c"]);
        t.row(vec!["1".into(), "2".into(), "3".into()]);
        t.row(vec!["x".into()]);
        assert_eq!(
            t.render(),
            "| a | b | c |\n| --- | --- | --- |\n| 1 | 2 | 3 |\n| x |  |  |\n"
        );
    }
}
