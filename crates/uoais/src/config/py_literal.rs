//! Python literals inside YAML strings (`(60000, 80000)`, `("train",)`): yacs runs
//! `ast.literal_eval` on every string value, so detectron2 configs write tuples this way.

use super::yaml_tree::Node;

/// The literal `s` denotes, or `None` when it is not one (then it stays a plain string).
pub fn parse(s: &str) -> Option<Node> {
    let mut p = Parser { s: s.as_bytes(), i: 0, depth: 0 };
    let v = p.value()?;
    p.ws();
    (p.i == p.s.len()).then_some(v)
}

/// Sequences nested deeper than this are not taken for literals (the parser recurses, and a
/// string of parentheses in a config must not overflow the stack).
const MAX_DEPTH: usize = 64;

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
    depth: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.s.get(self.i).is_some_and(|c| c.is_ascii_whitespace()) {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn value(&mut self) -> Option<Node> {
        match self.peek()? {
            b'(' => self.sequence(b')', true),
            b'[' => self.sequence(b']', false),
            b'\'' | b'"' => self.string(),
            c if c == b'-' || c == b'+' || c == b'.' || c.is_ascii_digit() => self.number(),
            _ => self.word(),
        }
    }

    /// `(a, b)` is a tuple, `(a)` just `a`, `(a,)` a 1-tuple; lists always lists.
    fn sequence(&mut self, close: u8, tuple: bool) -> Option<Node> {
        if self.depth >= MAX_DEPTH {
            return None;
        }
        self.depth += 1;
        let v = self.sequence_items(close, tuple);
        self.depth -= 1;
        v
    }

    fn sequence_items(&mut self, close: u8, tuple: bool) -> Option<Node> {
        self.i += 1;
        let mut items = Vec::new();
        let mut trailing_comma = false;
        loop {
            if self.peek()? == close {
                self.i += 1;
                break;
            }
            items.push(self.value()?);
            trailing_comma = false;
            match self.peek()? {
                b',' => {
                    self.i += 1;
                    trailing_comma = true;
                }
                c if c == close => {}
                _ => return None,
            }
        }
        if tuple && items.len() == 1 && !trailing_comma {
            return items.pop();
        }
        Some(Node::Seq(items))
    }

    fn string(&mut self) -> Option<Node> {
        let quote = self.s[self.i];
        self.i += 1;
        let mut out = Vec::new();
        loop {
            let c = *self.s.get(self.i)?;
            self.i += 1;
            match c {
                b'\\' => {
                    let e = *self.s.get(self.i)?;
                    self.i += 1;
                    out.push(match e {
                        b'n' => b'\n',
                        b't' => b'\t',
                        other => other,
                    });
                }
                c if c == quote => break,
                c => out.push(c),
            }
        }
        String::from_utf8(out).ok().map(Node::Str)
    }

    fn number(&mut self) -> Option<Node> {
        let start = self.i;
        while self.s.get(self.i).is_some_and(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'-' | b'+' | b'_')) {
            self.i += 1;
        }
        let text = std::str::from_utf8(&self.s[start..self.i]).ok()?.replace('_', "");
        if let Ok(i) = text.parse::<i64>() {
            return Some(Node::Int(i));
        }
        let f: f64 = text.parse().ok()?;
        // Rust accepts "inf"/"nan" spellings Python literals do not.
        text.bytes().all(|c| c.is_ascii_digit() || matches!(c, b'.' | b'-' | b'+' | b'e' | b'E')).then_some(Node::Float(f))
    }

    fn word(&mut self) -> Option<Node> {
        let start = self.i;
        while self.s.get(self.i).is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_') {
            self.i += 1;
        }
        match &self.s[start..self.i] {
            b"True" => Some(Node::Bool(true)),
            b"False" => Some(Node::Bool(false)),
            b"None" => Some(Node::Null),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_what_literal_eval_would() {
        assert_eq!(parse("(640, 480)"), Some(Node::Seq(vec![Node::Int(640), Node::Int(480)])));
        assert_eq!(parse("(\"uoais_sim_train_amodal\",)"), Some(Node::Seq(vec![Node::Str("uoais_sim_train_amodal".into())])));
        assert_eq!(parse("((1, 2.5), [True, None], 'a\\'b')").map(|n| n.describe()), Some("a list of 3 items".into()));
        assert_eq!(parse("(7)"), Some(Node::Int(7)));
        assert_eq!(parse("()"), Some(Node::Seq(vec![])));
        assert_eq!(parse("-1e-3"), Some(Node::Float(-1e-3)));
        assert_eq!(parse("GeneralizedRCNN"), None);
        assert_eq!(parse("BGR"), None);
        assert_eq!(parse("(1, 2"), None);
        assert_eq!(parse("1 2"), None);
        assert_eq!(parse("inf"), None);
        // Absurd nesting stays a plain string instead of overflowing the stack.
        assert_eq!(parse(&format!("{}1{}", "(".repeat(100_000), ")".repeat(100_000))), None);
        assert_eq!(parse(&format!("{}1,{}", "(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH))).map(|n| n.describe()), Some("a list of 1 items".into()));
    }
}
