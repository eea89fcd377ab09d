//! Options given by name (`method="banded"`, `on_invalid="nan"`, `follow="stable"`): each
//! option enum is declared once with [`named_options!`], which writes its names, `name()`,
//! [`std::str::FromStr`] (an [`crate::Error::InvalidInput`] naming the argument and listing
//! the choices) and [`std::fmt::Display`] from that one list.

/// Declares an option enum and its names:
///
/// ```ignore
/// named_options! {
///     /// doc
///     pub enum Method("method") { /// doc
///         Auto = "auto", Paper = "paper" }
/// }
/// ```
#[macro_export]
macro_rules! named_options {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident ($argument:literal) {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $crate::options::Named for $name {
            const ARGUMENT: &'static str = $argument;
            const NAMES: &'static [&'static str] = &[$($text),+];
            fn name(self) -> &'static str {
                match self {
                    $( $name::$variant => $text ),+
                }
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = $crate::Error;
            fn from_str(s: &str) -> $crate::Result<Self> {
                match s {
                    $( $text => Ok($name::$variant), )+
                    _ => Err($crate::Error::invalid(
                        $argument,
                        None,
                        format!(
                            "must be one of {}, got {s:?}",
                            $crate::options::quoted(<Self as $crate::options::Named>::NAMES)
                        ),
                    )),
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str($crate::options::Named::name(*self))
            }
        }
    };
}

/// An option enum declared by [`named_options!`].
pub trait Named: Copy + std::str::FromStr<Err = crate::Error> + 'static {
    /// The argument the option is passed as (`"method"`).
    const ARGUMENT: &'static str;
    /// Every accepted name, in declaration order.
    const NAMES: &'static [&'static str];
    /// The option's name, as accepted by [`std::str::FromStr`].
    fn name(self) -> &'static str;
}

/// `'a', 'b', 'c'`: the names of an option for its error message.
pub fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("'{n}'"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::Named;

    crate::named_options! {
        /// A test option.
        enum Colour("colour") { Red = "red", Dark = "dark-blue" }
    }

    #[test]
    fn names_parse_and_print_from_one_list() {
        assert_eq!("dark-blue".parse::<Colour>().unwrap(), Colour::Dark);
        assert_eq!(Colour::Red.to_string(), "red");
        assert_eq!(Colour::NAMES, ["red", "dark-blue"]);
        let e = "blue".parse::<Colour>().unwrap_err().to_string();
        assert_eq!(e, "colour must be one of 'red', 'dark-blue', got \"blue\"");
    }
}
